"""Solver comparison tests (ctrqp.solvers), generated over qpsolvers.available_solvers.

* every QP backend returns the TSGP closed form when no inequality is active (real
  kinematics of the paper robot and synthetic problems), per-backend tolerances;
* RR equals TSGP with alpha = 0, DLS tends to RR as its damping goes to 0;
* with active inequalities the QP answer satisfies them (and is the optimum of the
  equality-constrained problem on its active set) while TSGP may violate them;
* failures raise named errors carrying the problem.
"""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
import qpsolvers

import ctrqp
from ctrqp.errors import (
    ConfigurationError,
    NoSolutionFound,
    SolverNotAvailable,
    TaskDefinitionError,
)
from ctrqp.solvers import DLS, QP, RR, TSGP, SolverResult, build_problem, make_solver
from ctrqp.tasks import (
    AdaptiveGain,
    BodyVelocity,
    Equality,
    Inequality,
    JointLimits,
    Manipulability,
    Objective,
    ObstacleAvoidance,
    Task,
    TipPosition,
    VelocityLimits,
    prepare,
)

BACKENDS = list(qpsolvers.available_solvers)

#: Relative agreement with the closed form each backend reaches with ctrqp's settings.
RTOL = {"daqp": 1e-9, "quadprog": 1e-9, "osqp": 1e-8, "clarabel": 1e-7, "proxqp": 1e-6}


def close(x, ref, backend):
    x, ref = np.asarray(x), np.asarray(ref)
    tol = RTOL.get(backend, 1e-5) * max(np.linalg.norm(ref), 1e-2)
    return np.linalg.norm(x - ref) <= tol




@pytest.fixture(scope="module")
def shapes(robot, smooth_configs):
    """The fixed configurations plus random ones (exposed lengths 30..150 mm)."""
    out = [robot.solve(robot.q_from(alpha=a, gamma=g)) for a, g in smooth_configs]
    rng = np.random.default_rng(2024)
    while len(out) < len(smooth_configs) + 4:
        q = robot.random_q(rng, gamma_range=(0.03, 0.15))
        try:
            out.append(robot.solve(q))
        except ctrqp.ConvergenceError:
            continue
    return out


def obstacle_near(shape, distance=0.004):
    """A small cloud ``distance`` beside the middle of the backbone."""
    j = len(shape.s) // 2
    t = shape.rotations[j][:, 2]
    normal = np.cross(t, [0.0, 0.0, 1.0])
    normal /= np.linalg.norm(normal)
    rng = np.random.default_rng(j)
    return shape.positions[j] - distance * normal + 2e-4 * rng.normal(size=(20, 3))


def real_stacks(robot, shape):
    """Stacks without active inequalities at ``shape`` (hard limits far away)."""
    tip = shape.tip_position
    obstacle = ObstacleAvoidance(obstacle_near(shape), threshold=0.01, speed=0.001)
    return {
        "vmi": [TipPosition(tip + np.array([0.002, 0.0, 0.0])), JointLimits(robot),
                Manipulability("vmi", gain=0.5)],
        "weighted-adaptive": [TipPosition(tip + np.array([0.0, -0.0015, 0.001])),
                              JointLimits(robot),
                              Manipulability("vmi", gain=5.0, weighted=True, adaptive=True)],
        "obstacle": [TipPosition(tip + np.array([0.0, 0.0, 0.001])), obstacle,
                     Manipulability("body_vmi", obstacle=obstacle, gain=0.2),
                     JointLimits(robot), VelocityLimits(rotation=10.0, translation=1.0)],
        "two-objectives": [TipPosition(tip + np.array([0.001, 0.001, 0.0])), JointLimits(robot),
                           Manipulability("vmi", gain=0.3),
                           Manipulability("oriented_vmi", direction=[1, 0, 0], gain=-0.2,
                                          name="ovmi")],
    }


# --------------------------------------------------------------------------- synthetic tasks
class Fixed(Task):
    """A task returning given arrays (synthetic problems, duck-typed protocol checks)."""

    def __init__(self, *, A=None, b=None, W=None, grad=None, gain=0.0, adaptive=None, G=None,
                 h=None, lb=None, ub=None, name="fixed"):
        super().__init__(name=name)
        self.A, self.b, self.W, self.grad, self.gain = A, b, W, grad, gain
        self.adaptive, self.G, self.h, self.lb, self.ub = adaptive, G, h, lb, ub

    def equality(self, kin, dt):
        return None if self.A is None else Equality(self.A, self.b)

    def weight(self, kin):
        return self.W

    def objective(self, kin):
        if self.grad is None:
            return None
        return Objective(self.grad, self.gain, adaptive=self.adaptive)

    def inequality(self, kin, dt):
        if self.G is None and self.lb is None and self.ub is None:
            return None
        return Inequality(self.G, self.h, self.lb, self.ub)


def synthetic_kin(n=6):
    return SimpleNamespace(q=np.zeros(n))


def random_problem(rng, n=6, *, loose_inequalities=False):
    m = int(rng.integers(0, n))
    A = rng.normal(size=(m, n))
    b = rng.normal(size=m)
    if rng.random() < 0.5:
        W = np.diag(rng.uniform(1.0, 100.0, n))
    else:
        L = rng.normal(size=(n, n))
        W = L @ L.T + n * np.eye(n)
    grad = rng.normal(size=n)
    gain = float(rng.uniform(-2.0, 2.0))
    kw = {}
    if loose_inequalities:
        kw = {"G": rng.normal(size=(4, n)), "h": np.full(4, 1e3), "lb": np.full(n, -1e3),
              "ub": np.full(n, 1e3)}
    return [Fixed(A=A if m else None, b=b, name="rows"), Fixed(W=W, name="w"),
            Fixed(grad=grad, gain=gain, name="mu", **kw)]


# --------------------------------------------------------------------------- public surface
def test_public_surface():
    from ctrqp.solvers import DLS, QP, RR, TSGP  # noqa: F401 - the documented imports
    from ctrqp.tasks import JointLimits, Manipulability, TipPosition

    robot = ctrqp.paper_robot()
    q = robot.q_from(alpha=[0.0, 2.0, -1.0], gamma=[0.06, 0.05, 0.04])
    kin = robot.kinematics(q, hessians=True)
    stack = [TipPosition(target=kin.shape.tip[:3, 3] + [0.002, 0.0, 0.0]),
             JointLimits(robot), Manipulability("vmi", gain=0.5)]
    qdot_tsgp = TSGP().solve(kin, stack, dt=0.5)
    qdot_qp = QP("proxqp").solve(kin, stack, dt=0.5)
    assert np.asarray(qdot_tsgp).shape == (6,)
    assert close(qdot_qp, qdot_tsgp, "proxqp")
    # the drift bound scales the gain 0.5 down; the paper's form keeps it
    assert 0.0 < qdot_tsgp.alpha < 0.5 and qdot_tsgp.residual < 1e-12
    assert qdot_tsgp.alpha == pytest.approx(0.5 * qdot_tsgp.info["drift_scale"])
    assert TSGP(limits=False).solve(kin, stack, dt=0.5).alpha == 0.5
    assert qdot_qp.active == ("tip:x", "tip:y", "tip:z")
    assert qdot_tsgp.solve_time > 0.0 and qdot_qp.backend_time > 0.0


# --------------------------------------------------------------------------- QP == TSGP
@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_equals_tsgp_on_real_stacks(robot, shapes, backend):
    qp = QP(backend)
    for shape in shapes:
        for label, stack in real_stacks(robot, shape).items():
            kin = prepare(robot, shape.q, stack, guess=shape)
            ref = TSGP().solve(kin, stack, dt=0.5)
            assert ref.violated == (), label
            got = qp.solve(kin, stack, dt=0.5)
            assert got.active == ref.active, label  # no inequality active
            assert close(got, ref, backend), (label, np.asarray(got) - ref)
            assert got.alphas == pytest.approx(ref.alphas)
            if label == "obstacle":
                assert len(got.active) == 5


@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_equals_tsgp_on_random_problems(backend):
    rng = np.random.default_rng(7)
    qp = QP(backend)
    for trial in range(25):
        stack = random_problem(rng, loose_inequalities=trial % 2 == 1)
        ref = TSGP().solve(synthetic_kin(), stack, dt=0.1)
        got = qp.solve(synthetic_kin(), stack, dt=0.1)
        assert close(got, ref, backend), (trial, np.asarray(got) - ref)


def test_tsgp_is_the_gpm_formula():
    """Eq. GPM_equation written out with explicit inverses."""
    rng = np.random.default_rng(2)
    for _ in range(10):
        stack = random_problem(rng)
        problem = build_problem(synthetic_kin(), stack, 0.1)
        A, b, W = problem.A, problem.b, problem.W
        g, alpha = problem.objectives[0].gradient, problem.objectives[0].gain
        Wi = np.linalg.inv(W)
        if A.shape[0]:
            P = Wi @ A.T @ np.linalg.inv(A @ Wi @ A.T)
            ref = P @ b + alpha * (np.eye(6) - P @ A) @ Wi @ g
        else:
            ref = alpha * Wi @ g
        np.testing.assert_allclose(TSGP().solve(synthetic_kin(), stack, 0.1), ref,
                                   rtol=1e-9, atol=1e-12)


# --------------------------------------------------------------------------- RR, DLS
def test_rr_equals_tsgp_with_zero_alpha(robot, shapes):
    for shape in shapes:
        for stack in real_stacks(robot, shape).values():
            kin = prepare(robot, shape.q, stack, guess=shape)
            rr = RR().solve(kin, stack, 0.5)
            zero = [t for t in stack if not isinstance(t, Manipulability)]
            zero.append(Manipulability("vmi", gain=0.0))
            tsgp0 = TSGP().solve(kin, zero, 0.5)
            np.testing.assert_allclose(rr, tsgp0, rtol=1e-10, atol=1e-15)
            assert set(rr.alphas.values()) == {0.0} and rr.alpha == 0.0
    rng = np.random.default_rng(5)
    for _ in range(10):
        stack = random_problem(rng)
        stack[2].gain = 0.0
        np.testing.assert_allclose(RR().solve(synthetic_kin(), stack, 0.1),
                                   TSGP().solve(synthetic_kin(), stack, 0.1), atol=1e-12)


def test_dls_tends_to_rr(robot, shapes):
    for shape in shapes:
        stack = real_stacks(robot, shape)["vmi"]
        kin = prepare(robot, shape.q, stack, guess=shape)
        rr = np.asarray(RR().solve(kin, stack, 0.5))
        errors = [np.linalg.norm(DLS(damping=0.0, joint_weight=eps).solve(kin, stack, 0.5) - rr)
                  for eps in (1e-3, 1e-5, 1e-7, 1e-9)]
        assert errors[-1] < 1e-6 * np.linalg.norm(rr)
        assert all(e1 < e0 for e0, e1 in itertools.pairwise(errors))
        # both weights to 0 in a fixed ratio: RR with the weight damping I + joint_weight W
        W = stack[1].weight(kin)
        ref = RR().solve(kin, [stack[0], Fixed(W=0.5 * np.eye(6) + W, name="w")], 0.5)
        dls = DLS(damping=0.5e-9, joint_weight=1e-9).solve(kin, stack, 0.5)
        np.testing.assert_allclose(dls, ref, rtol=1e-5, atol=1e-9)
    # the paper's settings damp: a residual remains
    dls = DLS().solve(kin, stack, 0.5)
    assert dls.residual > 1e-6 and dls.alpha == 0.0


# --------------------------------------------------------------------------- inequalities
def near_limit_stack(robot):
    """gamma_1 just below its upper limit and a target the min-norm step reaches by
    extending tube 1 further."""
    q = robot.q_from(alpha=[0.2, 1.5, -0.7], gamma=[0.1985, 0.061, 0.043])
    shape = robot.solve(q)
    kin = robot.kinematics(q, guess=shape)
    target = shape.tip_position + 0.5 * 0.004 * kin.Jp[:, 1] / np.linalg.norm(kin.Jp[:, 1])
    return kin, [TipPosition(target), JointLimits(robot, adaptive=False, margin=1e-4)]


def kkt_on_active_set(result):
    """The equality-constrained optimum with the reported active rows as equalities."""
    p = result.problem
    rows, rhs = [p.A], [p.b]
    for i, name in enumerate(p.ineq_names):
        if name in result.active:
            rows.append(p.G[i:i + 1])
            rhs.append(p.h[i:i + 1])
    for k in range(p.n):
        if p.ub is not None and p.ub_names[k] in result.active:
            rows.append(np.eye(p.n)[k:k + 1])
            rhs.append(p.ub[k:k + 1])
        if p.lb is not None and p.lb_names[k] in result.active:
            rows.append(np.eye(p.n)[k:k + 1])
            rhs.append(p.lb[k:k + 1])
    A, b = np.vstack(rows), np.concatenate(rhs)
    g = sum((result.alphas[o.name] * o.gradient for o in p.objectives), np.zeros(p.n))
    K = np.block([[p.W, A.T], [A, np.zeros((A.shape[0], A.shape[0]))]])
    sol = np.linalg.lstsq(K, np.concatenate([g, b]), rcond=None)[0]
    return sol[:p.n]


@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_keeps_joint_limits_that_tsgp_breaks(robot, backend):
    kin, stack = near_limit_stack(robot)
    dt = 0.5
    tsgp = TSGP(limits=False).solve(kin, stack, dt)  # the paper's form
    assert "joint_limits:gamma_1_max" in tsgp.violated
    gamma_tsgp = robot.exposed_lengths(kin.q + dt * np.asarray(tsgp), check=False)
    assert gamma_tsgp[0] > robot.gamma_limits[1][0]  # TSGP leaves the limit
    for safe in (TSGP().solve(kin, stack, dt), RR().solve(kin, stack, dt)):
        assert safe.violated == ()
        assert "joint_limits:gamma_1_max" in safe.active
        assert safe.residual < 1e-6 * np.linalg.norm(safe.problem.b)  # tracking kept
    got = QP(backend).solve(kin, stack, dt)
    assert got.violated == ()
    assert "joint_limits:gamma_1_max" in got.active
    assert got.residual < 1e-6 * np.linalg.norm(got.problem.b)  # tracking still exact
    q1 = kin.q + dt * np.asarray(got)
    gamma = robot.exposed_lengths(q1, check=False)
    lo, hi = robot.gamma_limits
    assert np.all(gamma <= hi - 1e-4 + 1e-9) and np.all(gamma >= lo) and np.all(q1[1::2] <= 0)
    assert close(got, kkt_on_active_set(got), backend)


def test_hard_limits_hold_along_a_run(robot):
    """Ten QP steps that keep pushing tube 1 out: gamma_1 stops at gamma_max - margin, the
    adaptive weight stays finite, the tip tracks while it can."""
    q = robot.q_from(alpha=[0.2, 1.5, -0.7], gamma=[0.19, 0.061, 0.043])
    margin, dt = 1e-4, 0.5
    shape = robot.solve(q)
    tip = TipPosition(None)
    stack = [tip, JointLimits(robot, margin=margin)]
    solver = QP()
    hi = robot.gamma_limits[1]
    for _ in range(10):
        kin = prepare(robot, q, stack, guess=shape)
        direction = kin.Jp[:, 1] / np.linalg.norm(kin.Jp[:, 1])
        tip.set_target(kin.shape.tip_position + 0.003 * direction)
        try:
            result = solver.solve(kin, stack, dt)
        except NoSolutionFound:
            break  # the rows can no longer be met inside the limits: an honest failure
        q = q + dt * np.asarray(result)
        shape = kin.shape
        gamma = robot.exposed_lengths(q)
        assert np.all(gamma <= hi - margin + 1e-9) and np.all(q[1::2] <= 1e-12)
    assert robot.exposed_lengths(q)[0] > 0.1995


@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_honours_velocity_limits_and_random_active_sets(robot, shapes, backend):
    shape = shapes[0]
    stack = real_stacks(robot, shape)["vmi"]
    kin = prepare(robot, shape.q, stack, guess=shape)
    free = TSGP(limits=False).solve(kin, stack, 0.5)
    limit = 0.5 * np.max(np.abs(np.asarray(free)[0::2]))
    limited = [*stack, VelocityLimits(rotation=limit)]
    tsgp = TSGP(limits=False).solve(kin, limited, 0.5)
    assert tsgp.violated
    safe = TSGP().solve(kin, limited, 0.5)
    assert safe.violated == () and np.all(np.abs(np.asarray(safe)[0::2]) <= limit * (1 + 1e-9))
    got = QP(backend).solve(kin, limited, 0.5)
    assert got.violated == ()
    assert np.all(np.abs(np.asarray(got)[0::2]) <= limit * (1 + 1e-7))
    assert any(name.startswith("velocity_limits:alpha") for name in got.active)
    assert close(got, kkt_on_active_set(got), backend)
    # synthetic: random inequalities that cut the unconstrained optimum
    rng = np.random.default_rng(11)
    for _ in range(10):
        base = random_problem(rng)
        ref = np.asarray(TSGP().solve(synthetic_kin(), base, 0.1))
        G = rng.normal(size=(3, 6))
        h = G @ ref - rng.uniform(0.01, 0.1, 3)  # every row violated by the TSGP answer
        stack = [*base, Fixed(G=G, h=h, name="cut")]
        try:
            got = QP(backend).solve(synthetic_kin(), stack, 0.1)
        except NoSolutionFound:
            continue  # a random cut may be infeasible with the rows
        assert np.all(G @ np.asarray(got) <= h + 1e-6 * (1 + np.abs(h)))
        assert close(got, kkt_on_active_set(got), backend)


def test_obstacle_rows_are_met_by_tsgp(robot, shapes):
    for shape in shapes:
        stack = real_stacks(robot, shape)["obstacle"]
        kin = prepare(robot, shape.q, stack, guess=shape)
        result = TSGP().solve(kin, stack, 0.5)
        contact = stack[1].closest(kin.shape)
        v = Task.body_point(kin, contact.s).Jp @ np.asarray(result)
        assert v @ contact.rho == pytest.approx(0.001, rel=1e-9)
        assert abs(v @ contact.k) < 1e-12
        assert result.values["body_vmi"] > 0.0


def test_adaptive_alpha_balances_the_motions(robot, shapes):
    """||alpha N W^-1 grad||_W = ratio ||qdot_p||_W (uncapped), and the motions are
    W-orthogonal."""
    for shape in shapes:
        target = shape.tip_position + np.array([0.002, 0.0, 0.0])
        rule = AdaptiveGain(ratio=0.3)
        stack = [TipPosition(target), JointLimits(robot),
                 Manipulability("vmi", weighted=True, gain=1e9, adaptive=rule)]
        kin = prepare(robot, shape.q, stack, guess=shape)
        result = TSGP(limits=False).solve(kin, stack, 0.5)
        primary = np.asarray(RR(limits=False).solve(kin, stack, 0.5))
        null = np.asarray(result) - primary
        W = result.problem.W

        def wn(x, W=W):
            return np.sqrt(x @ W @ x)

        assert wn(null) == pytest.approx(0.3 * wn(primary), rel=1e-9)
        assert abs(null @ W @ primary) < 1e-9 * wn(null) * wn(primary)
        capped = [stack[0], stack[1], Manipulability("vmi", weighted=True, gain=1e-6,
                                                     adaptive=rule)]
        assert TSGP(limits=False).solve(kin, capped, 0.5).alpha == pytest.approx(1e-6)
        qp = QP(max_drift=None).solve(kin, stack, 0.5)
        assert qp.alpha == pytest.approx(result.alpha)
        assert QP().solve(kin, stack, 0.5).alpha == pytest.approx(
            TSGP().solve(kin, stack, 0.5).alpha)


def test_qp_without_rows_is_the_weighted_gradient():
    W = np.diag([1.0, 4.0, 1.0, 9.0, 1.0, 16.0])
    g = np.arange(1.0, 7.0)
    stack = [Fixed(W=W, name="w"), Fixed(grad=g, gain=0.5, name="mu")]
    for backend in BACKENDS:
        np.testing.assert_allclose(QP(backend).solve(synthetic_kin(), stack, 0.1),
                                   0.5 * g / np.diag(W), rtol=1e-6)
    np.testing.assert_allclose(TSGP().solve(synthetic_kin(), stack, 0.1), 0.5 * g / np.diag(W))


# --------------------------------------------------------------------------- errors
def test_singular_rows_raise_with_the_problem(robot, shapes):
    shape = shapes[0]
    target = shape.tip_position + np.array([0.001, 0, 0])
    stack = [TipPosition(target), TipPosition(target, name="again")]
    kin = prepare(robot, shape.q, stack, guess=shape)
    for solver in (RR(limits=False), TSGP(limits=False)):
        with pytest.raises(NoSolutionFound, match="condition number") as info:
            solver.solve(kin, stack, 0.5)
        assert info.value.problem["A"].shape == (6, 6)
    for solver in (RR(), TSGP()):  # limit-safe: the least-squares answer, no failure
        out = solver.solve(kin, stack, 0.5)
        np.testing.assert_allclose(out.qdot, RR().solve(kin, stack[:1], 0.5).qdot, atol=1e-9)
    # more rows than joints
    R = shape.rotations[-1]
    over = [TipPosition(target, orientation=R), BodyVelocity(0.05, [0.0, 0.0, 0.0])]
    kin = prepare(robot, shape.q, over, guess=shape)
    with pytest.raises(NoSolutionFound):
        TSGP(limits=False).solve(kin, over, 0.5)
    # DLS without damping on a redundant robot
    kin = prepare(robot, shape.q, stack[:1], guess=shape)
    with pytest.raises(NoSolutionFound, match="damping"):
        DLS(damping=0.0, joint_weight=0.0).solve(kin, stack[:1], 0.5)
    DLS(damping=0.0, joint_weight=0.0).solve(kin, over[:1], 0.5)  # square: fine


@pytest.mark.parametrize("backend", BACKENDS)
def test_infeasible_qp_raises_with_the_problem(backend):
    row = np.zeros((1, 6))
    row[0, 0] = 1.0
    stack = [Fixed(A=row, b=np.array([1.0]), name="rows"),
             Fixed(ub=np.full(6, 0.5), lb=np.full(6, -0.5), name="bounds")]
    with pytest.raises(NoSolutionFound) as info:
        QP(backend).solve(synthetic_kin(), stack, 0.1)
    assert info.value.problem["A"].shape == (1, 6)
    # the message names the conflict: the row and the bound it cannot pass, nothing else
    msg = str(info.value)
    assert "conflicting rows and bounds: rows:row0" in msg and "bounds:alpha_1_max" in msg
    assert "alpha_2" not in msg and "beta_1" not in msg
    conflict = [Fixed(G=np.eye(6)[:1], h=np.array([-1.0]), name="g"),
                Fixed(G=-np.eye(6)[:1], h=np.array([-1.0]), name="g2")]
    with pytest.raises(NoSolutionFound, match=r"g:row0.*g2:row0"):
        QP(backend).solve(synthetic_kin(), conflict, 0.1)


def test_unknown_or_missing_backend():
    with pytest.raises(SolverNotAvailable) as info:
        QP("simplex9000")
    assert str(qpsolvers.available_solvers) in str(info.value)
    with pytest.raises(SolverNotAvailable):
        QP(3)
    from ctrqp.solvers.backends import known_backends

    assert set(BACKENDS) <= set(known_backends())
    missing = sorted(set(known_backends()) - set(BACKENDS))
    if missing:
        with pytest.raises(SolverNotAvailable, match="not installed"):
            QP(missing[0])
    with pytest.raises(SolverNotAvailable):
        make_solver("newton")
    assert isinstance(make_solver("qp:" + BACKENDS[0]), QP)
    assert isinstance(make_solver("TSGP"), TSGP) and isinstance(make_solver("dls"), DLS)


@pytest.mark.parametrize("solver", [RR(), TSGP(), DLS()] + [QP(b) for b in BACKENDS],
                         ids=lambda s: getattr(s, "name", str(s)))
def test_nan_inputs_raise(solver):
    bad = np.ones((1, 6))
    bad[0, 2] = np.nan
    with pytest.raises(NoSolutionFound, match="non-finite"):
        solver.solve(synthetic_kin(), [Fixed(A=bad, b=np.ones(1))], 0.1)
    with pytest.raises(NoSolutionFound, match="non-finite"):
        solver.solve(synthetic_kin(), [Fixed(A=np.ones((1, 6)), b=np.array([np.inf]))], 0.1)
    kin = SimpleNamespace(q=np.array([0, np.nan, 0, 0, 0, 0.0]))
    with pytest.raises(NoSolutionFound):
        solver.solve(kin, [Fixed(A=np.ones((1, 6)), b=np.ones(1))], 0.1)
    with pytest.raises(NoSolutionFound, match="non-finite"):
        solver.solve(synthetic_kin(), [Fixed(grad=np.full(6, np.nan), gain=1.0)], 0.1)


def test_tasks_must_follow_the_contract():
    """A stack is a non-empty list of Task objects: anything else is named with its
    position (None, a number or a dict used to give q-dot = 0 silently)."""
    rows = Fixed(A=np.eye(6)[:2], b=np.array([1.0, -1.0]))
    for bad in (None, 3.0, {"equality": None}, object()):
        for solver in (TSGP(), RR(), DLS(), QP()):
            with pytest.raises(TaskDefinitionError, match="entry 1 is not a task"):
                solver.solve(synthetic_kin(), [rows, bad], 0.1)
    with pytest.raises(TaskDefinitionError, match="empty"):
        TSGP().solve(synthetic_kin(), [], 0.1)
    with pytest.raises(TaskDefinitionError, match="list of tasks"):
        TSGP().solve(synthetic_kin(), rows, 0.1)


def test_base_class_defaults_give_nothing():
    """A Task subclass overrides what it provides; the defaults add nothing."""

    class Rows(Task):
        def equality(self, kin, dt):
            return Equality(np.eye(6)[:2], np.array([1.0, -1.0]))

    class Bounds(Task):
        def inequality(self, kin, dt):
            return Inequality(lb=np.full(6, -0.5), ub=np.full(6, 0.5))

    stack = [Rows(name="rows"), Bounds(name="box")]
    r = TSGP(limits=False).solve(synthetic_kin(), stack, 0.1)
    np.testing.assert_allclose(r, [1, -1, 0, 0, 0, 0], atol=1e-15)
    assert r.active == ("rows:row0", "rows:row1")
    assert set(r.violated) == {"box:alpha_1_max", "box:beta_1_min"}
    safe = TSGP().solve(synthetic_kin(), stack, 0.1)  # the rows cannot be met: scaled
    np.testing.assert_allclose(safe, [0.5, -0.5, 0, 0, 0, 0], atol=1e-12)
    assert safe.violated == () and safe.info["scale"] == pytest.approx(0.5)
    with pytest.raises(NoSolutionFound):
        QP().solve(synthetic_kin(), stack, 0.1)


def test_stack_validation():
    rows = Fixed(A=np.ones((1, 6)), b=np.ones(1))
    for dt in (0.0, -1.0, np.nan, "x"):
        with pytest.raises(ConfigurationError):
            TSGP().solve(synthetic_kin(), [rows], dt)
    with pytest.raises(TaskDefinitionError, match="distinct names"):
        TSGP().solve(synthetic_kin(), [rows, Fixed(A=np.ones((1, 6)), b=np.ones(1))], 0.1)
    with pytest.raises(TaskDefinitionError):
        TSGP().solve(synthetic_kin(), rows, 0.1)
    with pytest.raises(TaskDefinitionError, match="columns"):
        TSGP().solve(synthetic_kin(), [Fixed(A=np.ones((1, 5)), b=np.ones(1))], 0.1)
    with pytest.raises(NoSolutionFound, match="positive definite"):
        TSGP().solve(synthetic_kin(), [rows, Fixed(W=-np.eye(6), name="w")], 0.1)
    with pytest.raises(NoSolutionFound, match="positive definite"):
        QP().solve(synthetic_kin(), [rows, Fixed(W=np.ones((6, 6)), name="w")], 0.1)
    for bad in ({"max_condition": 0.5}, {"max_condition": "big"}):
        with pytest.raises(TaskDefinitionError):
            TSGP(**bad)
    with pytest.raises(TaskDefinitionError):
        DLS(damping=-1.0)


# --------------------------------------------------------------------------- the result
def test_result_behaves_as_an_array():
    stack = [Fixed(A=np.eye(6)[:3], b=np.array([1.0, 2.0, 3.0]))]
    r = TSGP().solve(synthetic_kin(), stack, 0.1)
    assert isinstance(r, SolverResult)
    q = np.zeros(6)
    np.testing.assert_allclose(np.asarray(r), [1, 2, 3, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(q + 0.5 * r, [0.5, 1, 1.5, 0, 0, 0], atol=1e-15)
    assert isinstance(q + r, np.ndarray) and isinstance(r * 2.0, np.ndarray)
    assert len(r) == 6 and r[2] == pytest.approx(3.0) and r.shape == (6,)
    assert np.allclose(r, r.qdot) and list(r) == list(r.qdot)
    assert np.linalg.norm(r) == pytest.approx(np.sqrt(14.0))
    assert np.asarray(r, dtype=np.float32).dtype == np.float32
    assert "tsgp" in r.summary() and r.residual < 1e-12


def test_bench_step_smoke():
    from ctrqp.bench import bench_step

    report = bench_step(samples=2, seed=1, backends=BACKENDS[:1])
    assert set(report["solvers"]) == {"tsgp", "tsgp (limits=False)", f"qp:{BACKENDS[0]}"}
    for rec in report["solvers"].values():
        for key in ("step", "kinematics", "solve", "backend"):
            assert rec[key]["n"] == 2 and rec[key]["median_ms"] > 0.0
            assert rec[key]["p10_ms"] <= rec[key]["median_ms"] <= rec[key]["p90_ms"]
        assert rec["failures"] == 0
    assert sum(report["warm_methods"]["ctrqp"].values()) == 2
    assert set(report["warm_methods"]["ctrqp"]) <= {"chord", "newton", "continuation",
                                                    "restarts", "scipy-root"}


def test_bench_step_times_the_kinematics_as_the_loop_does_them():
    """``bench step`` prepares a step as the control loop does (the test after the
    kinematics, from their first-order pass): the same kinematics as ``prepare``, the shape
    tested, with the index of the test at construction."""
    from ctrqp.bench.step import loop_kinematics
    from ctrqp.mechanics.stability import elastic_stability

    robot = ctrqp.paper_robot()
    stack = [TipPosition(None), JointLimits(robot), Manipulability("vmi", weighted=True)]
    q0 = robot.q_from([0.3, 2.0, -1.0], [0.05, 0.04, 0.06])
    w = np.array([0.0, 0.05, -0.1, 0.0, 0.0, 1e-3])
    guess = robot.solve(q0, w)
    q = q0 + np.tile([0.01, -2e-4], robot.n)
    kin = loop_kinematics(ctrqp)(robot, q, stack, wrench=w, guess=guess)
    ref = prepare(robot, q, stack, wrench=w, guess=guess)
    np.testing.assert_allclose(kin.J, ref.J, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kin.dJ, ref.dJ, rtol=0, atol=1e-12)
    test = kin.shape.jacobi_test  # cached by the loop's step
    assert kin.shape._jacobi and test.index == elastic_stability(ref.shape).index
    # from the previous step's configuration: integrated from its tangent predictor
    from ctrqp.bench.step import previous_step

    code = {"pkg": ctrqp, "robot": robot, "stack": stack, "prepare": loop_kinematics(ctrqp)}
    previous, tip = previous_step(code, q0, w)
    assert isinstance(previous, ctrqp.Configuration) and previous.predicted(
        q - q0, np.zeros(6)) is not None
    np.testing.assert_array_equal(tip, guess.tip_position)
    kin2 = loop_kinematics(ctrqp)(robot, q, stack, wrench=w, guess=previous)
    np.testing.assert_allclose(kin2.J, ref.J, rtol=0, atol=1e-9 * np.abs(ref.J).max())
    assert kin2.dC is None and kin2.dJ is not None  # the stack needs dJ alone
