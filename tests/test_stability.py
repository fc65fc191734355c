"""Elastic stability: the conjugate-point count and the measure against closed forms, the
measure's gradient against finite differences of full solves, the equilibrium search."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

from ctrqp.errors import CompressiveLoadWarning, ConvergenceError, UnstableEquilibriumWarning
from ctrqp.mechanics import conjugate, core, stability
from ctrqp.mechanics.shooting import find_equilibria, solve_shape
from ctrqp.robot import Robot, Tube, paper_robot

NITI = {"youngs_modulus": 60e9, "shear_modulus": 23.1e9}
INNER = {"inner_diameter": 0.64e-3, "outer_diameter": 0.84e-3}  # the paper's tube 1
OUTER = {"inner_diameter": 0.953e-3, "outer_diameter": 1.27e-3}  # the paper's tube 2


def quiet_solve(robot, q, wrench=None, guess=None):
    """A solve whose instability warning is expected."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableEquilibriumWarning)
        warnings.simplefilter("ignore", CompressiveLoadWarning)  # loads of many Euler loads
        return robot.solve(q, wrench, guess=guess, prefer_stable=False)


# ----------------------------------------------------------------- Euler: clamped-free column
def euler_robot(length=0.1):
    """One straight tube exposed over ``length``; its Euler load ``pi^2 E I / (4 L^2)``."""
    tube = Tube(**INNER, straight_length=0.2, curved_length=0.05, curvature=0.0, **NITI)
    robot = Robot((tube,), max_step=0.001)
    return robot, np.array([0.0, length - tube.length]), (
        math.pi**2 * tube.bending_stiffness / (4.0 * length**2))


@pytest.mark.parametrize("factor", [0.5, 0.99, 1.01, 2.0, 8.0, 10.0, 30.0])
def test_euler_column_buckles_in_two_planes_at_the_euler_load(factor):
    robot, q, load = euler_robot()
    shape = quiet_solve(robot, q, [0.0, 0.0, -factor * load, 0.0, 0.0, 0.0])
    test = shape.jacobi_test
    omega_l = 0.5 * math.pi * math.sqrt(factor)
    # two planes, each with one negative eigenvalue per (k + 1/2) pi below omega L
    expected = 2 * sum(1 for k in range(10) if (k + 0.5) * math.pi < omega_l)
    assert test.index == expected
    assert shape.stable == (factor < 1.0)
    # the measure is det(B_u)(E I)^2 = cos^2(omega L): it touches zero at the double
    # bifurcation, and the count, not the determinant's sign, says which side is stable
    assert test.determinant == pytest.approx(math.cos(omega_l) ** 2, rel=2e-4, abs=1e-6)
    assert shape.stability == pytest.approx(test.determinant if factor < 1.0
                                            else -test.determinant)


def test_straight_torsion_free_state_has_stability_one():
    tubes = tuple(Tube(**d, straight_length=0.1, curved_length=0.05, curvature=0.0, **NITI)
                  for d in (INNER, OUTER))
    robot = Robot(tubes)
    shape = robot.solve(robot.q_from([0.4, -1.0], [0.03, 0.05]))
    assert shape.stability == pytest.approx(1.0, abs=1e-12)
    assert shape.stable


# ------------------------------------------------ two tubes: the reduced pendulum theta'' = c sin
def pendulum_robot(lam, straight, length=0.05):
    """Two tubes whose curved sections overlap over ``length`` from the constraint plane (both
    end there), straight parts ``straight`` behind it, curvatures set for ``lam = L sqrt(c)``;
    returns the robot, ``c`` and the transmission length ``ell_t`` of the relative twist."""
    probe = [Tube(**d, straight_length=straight, curved_length=length, curvature=1.0, **NITI)
             for d in (INNER, OUTER)]
    ei = [t.bending_stiffness for t in probe]
    gj = [t.torsional_stiffness for t in probe]
    unit = ei[0] * ei[1] / (ei[0] + ei[1]) * (1.0 / gj[0] + 1.0 / gj[1])
    kappa = lam / length / math.sqrt(unit)  # both tubes, c = kappa^2 unit
    tubes = tuple(Tube(**d, straight_length=straight, curved_length=length, curvature=kappa,
                       **NITI) for d in (INNER, OUTER))
    # theta(0) = alpha_2 - alpha_1 + l_s (u_2z - u_1z) with G J_1 u_1z + G J_2 u_2z = 0
    return Robot(tubes, max_step=0.001), kappa**2 * unit, straight


def pendulum_q(robot, relative):
    return np.array([0.0, -robot.tubes[0].straight_length, relative,
                     -robot.tubes[1].straight_length])


def threshold(c, ell_t):
    """``lam*``: the anti-aligned state is stable for ``L sqrt(c) < lam*`` (the Jacobi field
    ``cos(sqrt(c) (L - s))`` of the free tip meets ``dtheta - ell_t dtheta' = 0`` at the
    base), ``pi / 2`` without transmission."""
    return math.atan(1.0 / (math.sqrt(c) * ell_t))


def predicted_fold(c, ell_t, length=0.05):
    """The largest base rotation of the branch from the aligned state: the maximum over the tip
    twist theta_L of ``theta(0) - ell_t theta'(0)``, with ``theta'' = c sin(theta)``,
    ``theta(L) = theta_L``, ``theta'(L) = 0``."""

    def rotation(tip):
        sol = scipy.integrate.solve_ivp(lambda s, y: [y[1], c * math.sin(y[0])],
                                        (length, 0.0), [tip, 0.0], rtol=1e-12, atol=1e-14)
        return sol.y[0, -1] - ell_t * sol.y[1, -1]

    best = scipy.optimize.minimize_scalar(lambda t: -rotation(t), bounds=(1e-3, math.pi),
                                          method="bounded", options={"xatol": 1e-10})
    return rotation(best.x)


def sweep(robot, count=315):
    """Warm-started sweep of the relative base rotation from 0 up to 2 pi: the shapes of the
    branch of the aligned state until it is lost (no solution, unstable or a jump of the tip
    twist), and the rotation where it was lost (``None``: never)."""
    shapes, lost = [], None
    for relative in np.linspace(0.0, 2.0 * math.pi, count):
        try:
            shape = quiet_solve(robot, pendulum_q(robot, relative),
                                guess=shapes[-1] if shapes else None)
        except ConvergenceError:
            shape = None
        if shape is None or not shape.stable or (
                shapes and abs(shape.theta[-1, 0] - shapes[-1].theta[-1, 0]) > 1.0):
            lost = relative
            break
        shapes.append(shape)
    return shapes, lost


def fold_rotation(robot, shapes, lost, tol=1e-9):
    """Bisection for the last rotation where a warm start from the branch stays on it (stable,
    tip twist below pi)."""
    good, lo, hi = shapes[-1], shapes[-1].q[2], lost
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        try:
            shape = quiet_solve(robot, pendulum_q(robot, mid), guess=good)
            ok = shape.stable and shape.theta[-1, 0] < math.pi
        except ConvergenceError:
            ok = False
        lo, hi, good = (mid, hi, shape) if ok else (lo, mid, good)
    return lo, good


@pytest.mark.parametrize(("straight", "lam_factor", "stable"), [
    (1e-6, 0.9, True), (1e-6, 1.1, False),  # negligible transmission: lam* = pi / 2
    (0.03, 0.9, True), (0.03, 1.1, False),  # 30 mm behind the plane: lam* = 0.908 < pi / 2
])
def test_anti_aligned_pair_is_stable_below_the_pendulum_threshold(straight, lam_factor, stable):
    # lam* depends on c = (lam / L)^2 itself: solve lam = lam_factor lam*
    lam = scipy.optimize.brentq(lambda x: x - lam_factor * threshold((x / 0.05) ** 2, straight),
                                0.1, 3.0)
    robot, c, ell_t = pendulum_robot(lam, straight)
    assert 0.05 * math.sqrt(c) == pytest.approx(lam)
    shape = quiet_solve(robot, pendulum_q(robot, math.pi))
    np.testing.assert_allclose(shape.theta[:, 0], math.pi, atol=1e-12)  # theta = pi throughout
    assert shape.stable == stable
    assert shape.jacobi_test.index == (0 if stable else 1)
    if straight > 1e-3:
        assert threshold(c, ell_t) < math.pi / 2  # the transmission lowers the threshold


def test_branch_never_folds_below_the_threshold():
    robot = pendulum_robot(0.9 * math.pi / 2, 1e-6)[0]
    shapes, lost = sweep(robot)
    assert lost is None
    assert min(s.stability for s in shapes) > 0.0
    tips = [s.theta[-1, 0] for s in shapes]
    assert np.all(np.diff(tips) > 0.0)  # the tip twist follows the base rotation to 2 pi
    assert tips[-1] == pytest.approx(2.0 * math.pi, abs=1e-6)


@pytest.mark.parametrize(("lam", "straight"), [(1.2 * math.pi / 2, 1e-6), (1.3, 0.03)])
def test_branch_folds_where_the_measure_vanishes_at_the_pendulum_rotation(lam, straight):
    robot, c, ell_t = pendulum_robot(lam, straight)
    shapes, lost = sweep(robot)
    assert lost is not None
    found, last = fold_rotation(robot, shapes, lost)
    assert found == pytest.approx(predicted_fold(c, ell_t), abs=1e-6)
    # the measure falls to zero like sqrt(fold - rotation) along the branch
    assert 0.0 < last.stability < 1e-3
    below = found - np.array([1e-3, 2e-3, 4e-3])
    near = [quiet_solve(robot, pendulum_q(robot, r), guess=last).stability for r in below]
    fit = np.polyfit(below, np.square(near), 1)
    assert -fit[1] / fit[0] == pytest.approx(found, abs=1e-4)


# ----------------------------------------------------------------- the canonical Jacobi frames
LOADS = [np.zeros(6), np.array([0.1, -0.2, 0.05, 0.0, 0.0, 0.0]),
         np.array([0.1, -0.2, 0.05, 1e-3, -2e-3, 3e-3])]


@pytest.mark.parametrize("wrench", LOADS, ids=["unloaded", "force", "force+moment"])
def test_jacobi_frames_are_lagrangian_and_give_the_boundary_jacobian(robot, smooth_configs,
                                                                     wrench):
    for alpha, gamma in smooth_configs:
        shape = quiet_solve(robot, robot.q_from(alpha, gamma), wrench)
        points = np.asarray(shape.s)
        Bu, X, P, mu = stability._frames(shape, points)
        for Xj, Pj in zip(X, P, strict=True):  # X^T P symmetric (RK4: up to ~1e-8)
            sym = Xj.T @ Pj
            assert np.abs(sym - sym.T).max() <= 1e-6 * np.abs(sym).max()
        # the tip condition P + K X, K = -[mu]^ / 2 (tube 1 rows), is B_u up to row scales
        scale = stability._scales(shape)
        n = robot.n
        K = np.zeros((n + 2, n + 2))
        K[:3, :3] = -0.5 * np.array([[0.0, -mu[2], mu[1]], [mu[2], 0.0, -mu[0]],
                                     [-mu[1], mu[0], 0.0]])
        B = scale[:, None] * P[-1] + K @ (X[-1] / scale[:, None])
        tp = robot.tube_table
        rows = np.r_[tp[0, 1], tp[1:, 1], tp[:, 0].sum(), tp[:, 0].sum()]
        order = [2, *range(3, n + 2), 0, 1]  # canonical rows [x, y, z, p_i] -> b's rows
        np.testing.assert_allclose(B[order] / rows[:, None], Bu, rtol=0,  # R^T R = I to RK4
                                   atol=1e-6 * np.abs(Bu).max())


def random_equilibria(robot, seed: int, count: int):
    """The solved shapes of ``count`` random configurations, every other one under a random tip
    force (those without an equilibrium skipped)."""
    rng = np.random.default_rng(seed)
    for k in range(count):
        q = robot.random_q(rng)
        w = np.zeros(6) if k % 2 else np.r_[rng.uniform(-0.25, 0.25, 3), np.zeros(3)]
        try:
            yield quiet_solve(robot, q, w)
        except ConvergenceError:
            continue


def test_count_does_not_depend_on_the_sampling(robot):
    unstable = 0
    for shape in random_equilibria(robot, 11, 40):
        coarse = stability.elastic_stability(shape)
        fine = stability.elastic_stability(shape, samples=400, max_phase_step=math.pi / 16)
        assert coarse.index == fine.index
        assert coarse.value == pytest.approx(fine.value, rel=1e-12)
        unstable += coarse.index > 0
    assert unstable > 0  # the set has unstable equilibria of the paper robot


def test_grid_node_samples_give_the_side_step_counts(robot):
    """The default test samples the Jacobi fields at the integrator's grid nodes; sampling at
    evenly spaced side steps between them (the way it was computed before) counts the same and
    gives the same measure, on random loaded and unloaded equilibria; a grid too coarse for
    phase steps asked for falls back to the side steps."""
    tp = robot.tube_table
    checked = 0
    for shape in random_equilibria(robot, 5, 30):
        args = (tp, shape.q, shape.wrench, shape.y_u0, robot.max_step)
        _, b, _, path, _, nodes = core.evaluate_nodes(*args[:4], core.unknown_seeds(robot.n), 0,
                                                      np.zeros(0), robot.max_step, True)
        s, Bu = np.ascontiguousarray(path[:, 0]), np.ascontiguousarray(b[:, 1:])
        node = conjugate.node_count(*args[:3], s, nodes, 1, Bu, conjugate.MAX_PHASE_STEP)
        side = conjugate.side_count(*args, conjugate.SAMPLES, conjugate.MAX_PHASE_STEP)
        assert node[0] >= 0  # the grid was fine enough
        assert node[:2] == side[:2] and node[2] == side[2]
        assert conjugate.jacobi_count(*args, 0, conjugate.MAX_PHASE_STEP)[:3] == node[:3]
        fine = conjugate.node_count(*args[:3], s, nodes, 1, Bu, 1e-3)
        assert fine[0] == -1  # phase steps of 1e-3 need samples between the nodes
        assert conjugate.jacobi_count_at(*args, 1e-3, s, nodes, 1, Bu)[:3] == (
            conjugate.side_count(*args, conjugate.SAMPLES, 1e-3)[:3])
        checked += 1
    assert checked >= 20


def test_newton_fields_give_the_test_without_an_integration(robot, smooth_configs):
    """A shape that Newton finished keeps the Jacobi fields of its last integration (or the
    test the load continuation already made from them), and the test from them equals the
    test computed afresh (bit for bit)."""
    for alpha, gamma in smooth_configs:
        shape = solve_shape(robot, robot.q_from(alpha, gamma), LOADS[1], check_stability=False,
                            prefer_stable=False)
        assert shape.method in ("newton", "continuation") and not shape.untested
        fresh = stability.elastic_stability(shape)
        assert shape.jacobi_test == fresh and not shape._fields


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_det_phase_is_the_argument_of_the_determinant(seed):
    rng = np.random.default_rng(seed)
    X, P = rng.normal(size=(2, 5, 5))
    d = np.linalg.det(X + 1j * P)
    phase = conjugate.det_phase(X, P)
    assert np.exp(1j * phase) == pytest.approx(d / abs(d), abs=1e-12)


@pytest.mark.parametrize("singular", [False, True], ids=["invertible X", "singular X"])
def test_eigen_angles_are_those_of_w(singular):
    """On Lagrangian frames (``X^T P`` symmetric) the angles read from ``S = P X^-1`` (the
    Cayley transform) are the eigen-angles of ``W``; where ``X`` is singular the test takes
    them from ``W`` itself."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        A, B = rng.normal(size=(2, 5, 5))
        S = 3.0 * (A + A.T)
        X = B.copy()
        if singular:
            X[:, 0] = 0.0  # a Lagrangian plane with a singular X: add a column in P only
        P = S @ X
        if singular:
            P[:, 0] = rng.normal(size=5)
            P[:, 0] -= X @ np.linalg.lstsq(X, P[:, 0], rcond=None)[0]  # X^T P symmetric
        sym = X.T @ P
        assert np.abs(sym - sym.T).max() <= 1e-9 * np.abs(sym).max()
        Z = X + 1j * P
        w = np.linalg.eigvals(Z @ np.linalg.inv(np.conj(Z)))
        got = np.exp(1j * conjugate.eigen_angles(X, P))
        gap = np.abs(got[:, None] - w[None, :])  # the same points of the unit circle
        assert gap.min(axis=0).max() <= 1e-9 and gap.min(axis=1).max() <= 1e-9


# ----------------------------------------------------------------- energy and the equilibria
def elastic_energy(shape):
    """Elastic energy of an unloaded shape: bending and torsion of the exposed tubes (midpoint
    rule on the path) plus the straight transmissions behind the plane."""
    robot, q = shape.robot, shape.q
    tp = robot.tube_table
    ends = stability.tube_ends(robot, q)
    starts = np.maximum(q[1::2] + tp[:, 3], 0.0)
    s = np.asarray(shape.s)
    mid = 0.5 * (s[1:] + s[:-1])
    avg = lambda a: 0.5 * (a[1:] + a[:-1])  # noqa: E731
    theta = np.column_stack([np.zeros(len(mid)), avg(shape.theta)])
    torsion, m = avg(shape.torsion), avg(shape.moment[:, :2])
    present = mid[:, None] < ends[None, :]
    curved = present & (mid[:, None] > starts[None, :])
    ei = present * tp[:, 0]
    ux = (m[:, 0] + np.sum(curved * tp[:, 0] * tp[:, 2] * np.cos(theta), 1)) / ei.sum(1)
    uy = (m[:, 1] + np.sum(curved * tp[:, 0] * tp[:, 2] * np.sin(theta), 1)) / ei.sum(1)
    uix = np.cos(theta) * ux[:, None] + np.sin(theta) * uy[:, None] - curved * tp[:, 2]
    uiy = -np.sin(theta) * ux[:, None] + np.cos(theta) * uy[:, None]
    density = 0.5 * np.sum(ei * (uix**2 + uiy**2) + present * tp[:, 1] * torsion**2, axis=1)
    transmission = 0.5 * np.sum(tp[:, 1] * np.asarray(shape.torsion[0]) ** 2 * -q[1::2])
    return float(np.sum(density * np.diff(s)) + transmission)


def test_equilibria_of_a_snapping_configuration_stable_first_and_lower_in_energy():
    robot = paper_robot()
    q = robot.q_from([0.0, math.pi, 0.0], [0.03, 0.04, 0.08])  # tube 2 turned by pi
    shapes = find_equilibria(robot, q)
    assert [s.stable for s in shapes] == [True, True, False]
    mirror, other, untwisted = shapes
    np.testing.assert_allclose(mirror.tip_position * [-1, 1, 1], other.tip_position, atol=1e-9)
    assert mirror.stability == pytest.approx(other.stability, rel=1e-9)
    np.testing.assert_allclose(untwisted.y_u0, 0.0, atol=1e-9)  # the default cold solve's
    assert untwisted.jacobi_test.index == 1
    # the stable equilibria are local minima of the energy, the unstable one a saddle above
    energies = [elastic_energy(s) for s in shapes]
    assert energies[0] == pytest.approx(energies[1], rel=1e-9)
    assert energies[2] > energies[0] * 1.005  # 0.9 % above
    with pytest.warns(UnstableEquilibriumWarning, match="elastically unstable"):
        robot.solve(q, prefer_stable=False)
    assert robot.solve(q).stable  # the default cold solve finds a mirror equilibrium
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnstableEquilibriumWarning)
        robot.solve(q, guess=mirror)  # the warm start stays on the stable branch
        solve_shape(robot, q, check_stability=False, prefer_stable=False)


ISSUE_Q = np.array([-1.0036, -0.2139, -1.6497, -0.0149, -2.7153, -0.059])
ISSUE_W = np.array([-0.128, -0.1055, -0.0779, 0.0049, 0.0009, -0.0031])


def test_cold_solve_snaps_through_folds_of_the_load_continuation():
    """The issue's example: the load continuation from the unloaded shape ends at a fold; the
    equilibrium the robot snaps to, which random-start Newton finds, is found."""
    robot = paper_robot()
    shape = robot.solve(ISSUE_Q, ISSUE_W)
    assert shape.method == "snap-through"
    assert shape.residual <= 1e-10
    assert shape.stable
    tp = robot.tube_table
    again = core.newton(tp, ISSUE_Q, ISSUE_W, shape.y_u0 + 1e-3, robot.max_step, 1e-10, 30, 20)
    np.testing.assert_allclose(again[0], shape.y_u0, atol=1e-8)


def test_find_equilibria_under_load_returns_the_snapped_equilibrium_first():
    robot = paper_robot()
    shapes = find_equilibria(robot, ISSUE_Q, ISSUE_W)
    default = robot.solve(ISSUE_Q, ISSUE_W)
    assert shapes[0].stable
    np.testing.assert_allclose(shapes[0].y_u0, default.y_u0, atol=1e-9)
    scale = np.r_[1.0, 1.0, 1.0, [1.0 / robot.tube_table[:, 0].sum()] * 2]
    for i, a in enumerate(shapes):  # distinct
        for b in shapes[i + 1:]:
            assert np.abs(scale * (a.y_u0 - b.y_u0)).max() > 1e-6
    assert [s.stable for s in shapes] == sorted((s.stable for s in shapes), reverse=True)


def test_warm_start_past_a_fold_falls_back_to_the_cold_solve():
    robot, c, ell_t = pendulum_robot(1.2 * math.pi / 2, 1e-6)
    fold = predicted_fold(c, ell_t)
    near = quiet_solve(robot, pendulum_q(robot, fold - 0.01),
                       guess=sweep(robot)[0][-1])
    assert near.stable and near.theta[-1, 0] < math.pi
    beyond = quiet_solve(robot, pendulum_q(robot, fold + 0.01), guess=near)  # no branch here
    assert beyond.residual <= 1e-10
    assert beyond.method == "cold-fallback"
    assert abs(beyond.theta[-1, 0] - near.theta[-1, 0]) > 1.0  # it snapped


@pytest.mark.parametrize("wrench", [[0.0, 0.0, -1e4, 0.0, 0.0, 0.0],  # 10 kN: no equilibrium
                                    [0.0, 0.0, 0.0, 0.0, 0.0, 1e2]])
def test_convergence_error_reports_the_best_finite_residual_and_the_starts(wrench):
    robot = paper_robot()
    q = robot.q_from([0.3, 2.0, -1.0], [0.03, 0.04, 0.08])
    with pytest.raises(ConvergenceError) as info:
        robot.solve(q, wrench)
    err = info.value
    assert err.starts > 10
    assert f"{err.starts} starts" in str(err)
    assert 0.0 <= err.load < 1.0  # how far the load continuation got
    assert f"reached {err.load:.3g} of the wrench" in str(err)
    if math.isfinite(err.residual):
        assert 1e-10 < err.residual and f"residual {err.residual:.3g} 1/m" in str(err)
    else:  # a force of kilonewtons: every integration under the full load diverges
        assert "no finite boundary residual under the full wrench" in str(err)


# ----------------------------------------------------------------- the gradient
@pytest.mark.parametrize("wrench", LOADS, ids=["unloaded", "force", "force+moment"])
def test_gradient_matches_finite_differences_of_full_solves(robot, smooth_configs, wrench):
    for alpha, gamma in smooth_configs:
        q = robot.q_from(alpha, gamma)
        shape = robot.solve(q, wrench)
        test, grad = stability.stability_gradient(shape)
        assert test == shape.jacobi_test
        fd = np.zeros(robot.dof)
        h = 1e-6
        for k in range(robot.dof):
            dq = np.zeros(robot.dof)
            dq[k] = h
            fd[k] = (robot.solve(q + dq, wrench, guess=shape).stability
                     - robot.solve(q - dq, wrench, guess=shape).stability) / (2.0 * h)
        scale = max(np.linalg.norm(fd), 1e-3 * abs(test.value))  # torsion-free: grad 0
        assert np.linalg.norm(grad - fd) <= 1e-5 * scale


# ----------------------------------------------------------------- the task
def test_elastic_stability_task_objective_and_barrier(robot, smooth_configs):
    from ctrqp.derivatives import kinematics_at
    from ctrqp.tasks.stability import ElasticStability

    shape = robot.solve(robot.q_from(*smooth_configs[0]), LOADS[1])
    kin = kinematics_at(shape)
    test, grad = stability.stability_gradient(shape)
    task = ElasticStability(gain=2.0, minimum=0.1, barrier_gain=0.5)
    ob = task.objective(kin)
    np.testing.assert_allclose(ob.gradient, grad / test.value)  # grad log S
    assert ob.gain == 2.0 and ob.value == test.value
    ineq = task.inequality(kin, 0.5)
    np.testing.assert_allclose(ineq.G, -grad[None, :])
    np.testing.assert_allclose(ineq.h, [0.5 * (test.value - 0.1) / 0.5])
    assert ineq.names == ("elastic_stability:minimum",)
    assert ElasticStability(barrier=False).inequality(kin, 0.5) is None
    assert ElasticStability(objective=False).objective(kin) is None


@pytest.mark.parametrize("options", [{"gain": math.nan}, {"minimum": -0.1},
                                     {"barrier_gain": 1.5}, {"adaptive": "yes"},
                                     {"objective": False, "barrier": False}])
def test_elastic_stability_task_rejects_bad_options(options):
    from ctrqp.errors import TaskDefinitionError
    from ctrqp.tasks.stability import ElasticStability

    with pytest.raises(TaskDefinitionError):
        ElasticStability(**options)


def test_stability_scenario_plain_run_crosses_zero_and_stabilised_runs_do_not():
    """tasks/stability.toml: the recorded measure of plain TSGP crosses zero (snap events in
    its metrics, one warning for the run); the stabilised runs stay stable."""
    from pathlib import Path

    from ctrqp.scenario import load_scenario

    scn = load_scenario(Path(__file__).resolve().parents[1] / "tasks" / "stability.toml")
    start = scn.robot.solve(scn.q0, scn.wrench)
    with pytest.warns(UnstableEquilibriumWarning, match="tsgp on stability: .* unstable"):
        plain = scn.run("tsgp")
    assert plain.completed and plain.position_error.max() < 1e-4
    assert plain.stability.min() < 0.0 < plain.stability[0]  # through a bifurcation
    first = int(np.flatnonzero(plain.stability_index > 0)[0])
    assert plain.stability[first - 1] > 0.0 > plain.stability[first] and plain.snap[first]
    assert plain.metrics()["snap_events"] >= 1 and plain.metrics()["unstable_steps"] > 0
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnstableEquilibriumWarning)  # none may be raised
        stable = {name: scn.run(name) for name in ("tsgp_stable", "qp_barrier")}
    for name, result in stable.items():
        assert result.completed and result.position_error.max() < 1e-4, name
        assert result.metrics()["snap_events"] == 0 and not np.any(result.stability_index)
    assert stable["tsgp_stable"].stability.min() > start.stability * 0.99
    assert stable["qp_barrier"].stability.min() > 0.1 - 1e-3  # the barrier holds the minimum


def test_kinematics_and_configuration_carry_the_measure_and_its_gradient():
    from ctrqp import Configuration
    from ctrqp.mechanics.stability import stability_gradient

    robot = paper_robot()
    q = robot.q_from([0.3, 2.0, -1.0], [0.05, 0.04, 0.06])
    w = [0.0, 0.05, -0.1, 0.0, 0.0, 0.0]
    kin = robot.kinematics(q, w, stability=True)
    test, grad = stability_gradient(robot.solve(q, w))
    assert kin.stability == pytest.approx(test.value, rel=1e-12)
    assert kin.stability_index == test.index == 0
    np.testing.assert_allclose(kin.stability_gradient, grad, rtol=1e-10, atol=1e-14)
    assert robot.kinematics(q, w).stability is None  # only when asked
    cfg = Configuration(robot, q, w)
    plain = cfg.kinematics(hessians=True)
    assert plain.stability is None
    with_it = cfg.kinematics(stability=True)  # completes the cached entry
    assert with_it.hessians and with_it.stability == pytest.approx(test.value, rel=1e-12)
    assert cfg.kinematics(stability=True) is with_it


def test_a_loop_configuration_reads_its_test_from_the_kinematics(robot, smooth_configs):
    """Without ``check_stability`` (the control loop's configurations, and those derived from
    them) the test waits; after the kinematics it comes from their first-order pass, with the
    index and the measure (to rounding) of the test computed afresh."""
    from ctrqp import Configuration

    rng = np.random.default_rng(3)
    for (alpha, gamma), w in zip(smooth_configs, [*LOADS[:2]] * len(smooth_configs),
                                 strict=False):
        cfg = Configuration(robot, robot.q_from(alpha, gamma), w, check_stability=False)
        qdot = rng.uniform(-1.0, 1.0, robot.dof) * np.tile([0.02, 2e-4], robot.n)
        nxt = cfg.integrate(qdot, 0.5)
        assert not nxt.check_stability and not nxt.shape._jacobi  # not tested yet
        nxt.kinematics(hessians=True)
        assert not nxt.shape.untested
        test, fresh = nxt.shape.jacobi_test, stability.elastic_stability(nxt.shape)
        assert (test.index, test.conjugate) == (fresh.index, fresh.conjugate)
        assert test.value == pytest.approx(fresh.value, rel=1e-10)
        tested = Configuration(robot, nxt.q, w)  # the default: tested at once
        assert tested.shape._jacobi and not tested.shape._fields
        tested.kinematics()
        assert not tested.shape._fields  # nothing kept for a test already done


def test_robot_equilibria_lists_the_stable_ones_first():
    robot = paper_robot()
    q = robot.q_from([0.0, math.pi, 0.0], [0.03, 0.04, 0.08])
    shapes = robot.equilibria(q)
    assert len(shapes) >= 3
    flags = [s.stable for s in shapes]
    assert flags == sorted(flags, reverse=True) and flags[0] and not flags[-1]
    assert all(s.residual <= 1e-10 for s in shapes)


def test_elastic_stability_is_a_task_file_type():
    from ctrqp.tasks import ElasticStability, task_types

    assert task_types()["elastic_stability"] is ElasticStability
    assert ElasticStability.needs_stability and not ElasticStability.needs_hessians


def test_generalized_eigenvalues_are_scipys():
    """The direct LAPACK call of the non-conservative count gives SciPy's eigenvalues bit for
    bit, infinite ones (singular B) included, and refuses NaN."""
    import scipy.linalg

    rng = np.random.default_rng(7)
    for k in range(200):
        A, B = rng.standard_normal((2, 5, 5))
        if k % 4 == 0:
            B[:, k % 5] = 0.0  # an infinite eigenvalue
        ref = scipy.linalg.eigvals(A, B)
        got = stability.generalized_eigenvalues(A, B)
        assert np.array_equal(np.isinf(got), np.isinf(ref))
        assert np.array_equal(got[~np.isinf(got)], ref[~np.isinf(ref)])
        if k % 4 == 0:
            assert np.isinf(got).any()
    A = np.eye(5)
    A[2, 2] = np.nan
    with pytest.raises(ValueError, match="infs or NaNs"):
        stability.generalized_eigenvalues(A, np.eye(5))
