"""Limit-safe closed forms (saturation in the null space), the joint space as rows, the
drift bound and the loop's guard."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import ctrqp
from ctrqp.configuration import Configuration
from ctrqp.control import guard
from ctrqp.errors import ConfigurationError
from ctrqp.solvers import QP, RR, TSGP, build_problem
from ctrqp.solvers.saturation import drift_scale, rows
from ctrqp.tasks import (
    Equality,
    Inequality,
    JointLimits,
    Manipulability,
    Objective,
    Task,
    TipPosition,
)


class Fixed(Task):
    def __init__(self, *, A=None, b=None, W=None, grad=None, gain=0.0, G=None, h=None, lb=None,
                 ub=None, name="fixed"):
        super().__init__(name=name)
        self.A, self.b, self.W, self.grad, self.gain = A, b, W, grad, gain
        self.G, self.h, self.lb, self.ub = G, h, lb, ub

    def equality(self, kin, dt):
        return None if self.A is None else Equality(self.A, self.b)

    def weight(self, kin):
        return self.W

    def objective(self, kin):
        return None if self.grad is None else Objective(self.grad, self.gain)

    def inequality(self, kin, dt):
        if self.G is None and self.lb is None:
            return None
        return Inequality(self.G, self.h, self.lb, self.ub)


def random_stack(rng, n=6):
    m = int(rng.integers(1, 4))
    A = rng.normal(size=(m, n))
    b = rng.normal(size=m)
    W = np.diag(rng.uniform(1.0, 10.0, n))
    box = rng.uniform(0.05, 1.0, n)
    G = rng.normal(size=(3, n))
    h = rng.uniform(0.0, 1.0, 3)
    return [Fixed(A=A, b=b, name="rows"), Fixed(W=W, name="w"),
            Fixed(grad=rng.normal(size=n), gain=float(rng.uniform(-1, 1)), G=G, h=h, lb=-box,
                  ub=box, name="limits")]


def test_joint_space_rows_are_the_strict_check(robot):
    js = robot.joint_space
    assert js.G.shape == (6, 6) and len(js.names) == 6
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = robot.random_q(rng)
        assert np.all(js.slack(q) >= -1e-12)
        bad = q + rng.normal(scale=0.05, size=6)
        try:
            robot.check_q(bad, strict=True)
            inside = True
        except ConfigurationError:
            inside = False
        assert inside == bool(np.all(js.slack(bad) >= -1e-12))
    free = ctrqp.Robot(robot.tubes, ordered_bases=False)
    assert free.joint_space.G.shape == (9, 6)  # gamma limits and beta_i <= 0


def test_step_fraction_is_a_ratio_test(robot, smooth_configs):
    q = robot.q_from(*smooth_configs[0])
    js = robot.joint_space
    step = np.zeros(6)
    step[5] = -1.0  # beta_3 far backwards
    tau = js.step_fraction(q, step, margin=1e-4)
    assert 0.0 < tau < 1.0
    assert np.min(js.slack(q + tau * step)) == pytest.approx(1e-4, abs=1e-12)
    assert js.step_fraction(q, 1e-6 * step) == 1.0


@pytest.mark.parametrize("seed", range(40))
def test_saturated_steps_keep_every_row(seed):
    rng = np.random.default_rng(seed)
    stack = random_stack(rng)
    kin = SimpleNamespace(q=np.zeros(6))
    for solver in (RR(), TSGP()):
        out = solver.solve(kin, stack, 0.1)
        assert out.violated == (), solver
        scale = out.info["scale"]
        assert 0.0 <= scale <= 1.0
        A, b = out.problem.A, out.problem.b
        primary = out.qdot if isinstance(solver, RR) else None
        if primary is not None:  # the task is scaled, never turned
            np.testing.assert_allclose(A @ primary, scale * b, atol=1e-8 * (1 + np.abs(b).max()))


def test_without_active_rows_the_limit_safe_forms_are_the_papers():
    rng = np.random.default_rng(7)
    hits = 0
    for _ in range(30):
        stack = random_stack(rng)
        stack[2].lb, stack[2].ub = -1e3 * np.ones(6), 1e3 * np.ones(6)
        stack[2].h = 1e3 * np.ones(3)
        kin = SimpleNamespace(q=np.zeros(6))
        for safe, paper in ((TSGP(), TSGP(limits=False)), (RR(), RR(limits=False))):
            np.testing.assert_allclose(safe.solve(kin, stack, 0.1).qdot,
                                       paper.solve(kin, stack, 0.1).qdot, atol=1e-10)
            hits += 1
    assert hits == 60


def test_saturation_meets_the_task_when_the_qp_can(robot, smooth_configs):
    """A tip step that pushes gamma_1 to its upper limit: RR and TSGP saturate beta_1's share
    and still meet the tip rows exactly, as the QP does."""
    q = robot.q_from(alpha=[0.2, 1.5, -0.7], gamma=[0.1995, 0.061, 0.043])
    cfg = Configuration(robot, q)
    direction = cfg.kinematics().Jp[:, 1]
    target = cfg.tip + 0.003 * direction / np.linalg.norm(direction)
    for solver, hard in ((RR(), False), (TSGP(), False), (QP(), True)):
        stack = [TipPosition(target), JointLimits(robot, hard=hard)]  # the QP needs the rows
        out = solver.solve(cfg, stack, 0.5)
        assert out.residual < 1e-9 * np.linalg.norm(out.problem.b), solver
        nxt = cfg.integrate(out.qdot, 0.5)
        assert robot.exposed_lengths(nxt.q)[0] <= 0.2 - 0.99e-4
    paper = RR(limits=False).solve(cfg, stack[:1], 0.5)
    with pytest.raises(ConfigurationError, match="gamma_1"):
        cfg.integrate(paper.qdot, 0.5)


def test_drift_bound(robot, smooth_configs):
    """The objective's null-space motion predicts at most ``max_drift`` of second-order tip
    drift; without a bound the same stack predicts more."""
    q = robot.q_from(*smooth_configs[1])
    cfg = Configuration(robot, q)
    stack = [TipPosition(cfg.tip + np.array([0.001, 0.0, 0.0])), JointLimits(robot),
             Manipulability("vmi", gain=50.0)]
    kin = cfg.kinematics(hessians=True)
    problem = build_problem(kin, stack, 0.5)
    paper = TSGP(limits=False).solve(kin, stack, 0.5).qdot
    primary = RR(limits=False).solve(kin, stack, 0.5).qdot
    motion = paper - primary
    assert drift_scale(problem, primary, motion, 1e-5) < 1.0  # the paper's gain drifts more
    safe = TSGP(max_drift=1e-5).solve(kin, stack, 0.5)
    dq_n = (safe.qdot - primary) * 0.5
    dq_p = primary * 0.5
    drift = np.einsum("j,ijk,k->i", dq_p, kin.dJp, dq_n) + 0.5 * np.einsum(
        "j,ijk,k->i", dq_n, kin.dJp, dq_n)
    assert np.linalg.norm(drift) <= 1e-5 * (1 + 1e-9)
    assert safe.alpha == pytest.approx(
        50.0 * safe.info["objective_scale"] * safe.info["drift_scale"])


def test_guard(robot, smooth_configs):
    cfg = Configuration(robot, robot.q_from(*smooth_configs[0]))
    qdot = np.zeros(6)
    qdot[5] = -1.0
    kept, tau = guard(cfg, qdot, 0.5)
    assert 0.0 < tau < 1.0
    np.testing.assert_allclose(kept, tau * qdot)
    cfg.integrate(kept, 0.5)  # inside
    assert guard(cfg, 1e-6 * qdot, 0.5)[1] == 1.0


def test_rows_of_a_problem_include_the_joint_space(robot, smooth_configs):
    cfg = Configuration(robot, robot.q_from(*smooth_configs[0]))
    problem = build_problem(cfg.kinematics(), [TipPosition(cfg.tip)], 0.5)
    r = rows(problem)
    assert r.names == tuple(f"joint_space:{nm}" for nm in robot.joint_space.names)
    assert np.all(r.d >= 0.0)  # standing still is always allowed
