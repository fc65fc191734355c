"""Shape solver (issue 2, "How it is checked"): closed forms, the independent SciPy reference
(:mod:`reference`), convergence order of the fixed-step scheme, warm starts, several
equilibria and failure reporting."""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings

import numpy as np
import pytest

from ctrqp import ConvergenceError, Robot, paper_robot
from ctrqp.errors import CompressiveLoadWarning, UnstableEquilibriumWarning

try:
    from reference import reference_tip
except ImportError:  # tests/ imported as a package
    from tests.reference import reference_tip

TIP_TOL = 1e-6  # m: the agreement with the SciPy reference at the default resolution
EXACT_TOL = 1e-10  # m: closed forms at a refined resolution (model identity, not accuracy)
UNIT = 0.01  # m: segment lengths of the convergence-order configuration are multiples of this


# --------------------------------------------------------------------------- helpers
def refined(robot: Robot, k: int) -> Robot:
    """``robot`` with a finer or coarser fixed-step grid, ``k`` steps per ``UNIT`` of arc length.

    Works with either resolution parameter of :class:`Robot`: ``max_step`` (m; a segment of
    length ``L`` gets ``ceil(L / max_step)`` steps) or ``steps`` (per segment). The tiny
    factor keeps ``ceil`` from adding a step where ``L / max_step`` is an integer up to
    round-off. With ``steps``, ``k`` is the count per segment: doubling ``k`` still halves h.
    """
    names = {f.name for f in dataclasses.fields(Robot)}
    if "max_step" in names:
        return dataclasses.replace(robot, max_step=UNIT / k * (1.0 + 1e-9))
    return dataclasses.replace(robot, steps=k)


def fine(robot: Robot) -> Robot:
    return refined(robot, 64)


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def straight(robot: Robot) -> Robot:
    """The same tubes without pre-curvature."""
    return dataclasses.replace(
        robot, tubes=tuple(dataclasses.replace(t, curvature=0.0) for t in robot.tubes))


def planar_tip(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Exact tip pose of an untwisted, unloaded robot with all alphas equal.

    Piecewise-constant curvature ``sum(E I kappa) / sum(E I)`` over the tubes present (and
    curved) on each piece between breakpoints, composed as planar arcs about the local x axis
    of the base frame ``Rz(alpha)``: each arc of curvature c and length l rotates the frame by
    ``Rx(c l)`` and moves it by ``[0, -(1 - cos c l) / c, sin(c l) / c]`` in the current frame.
    """
    beta = q[1::2]
    ends = [b + t.straight_length + t.curved_length for b, t in zip(beta, robot.tubes,
                                                                      strict=True)]
    trans = [b + t.straight_length for b, t in zip(beta, robot.tubes, strict=True)]
    cuts = sorted({0.0, *ends, *[t for t in trans if t > 0.0]})
    cuts = [c for c in cuts if c <= ends[0]]
    g = np.eye(4)
    g[:3, :3] = rz(q[0])
    for a, b in itertools.pairwise(cuts):
        length = b - a
        if length <= 0.0:
            continue
        mid = 0.5 * (a + b)
        ei = [t.bending_stiffness for t, e in zip(robot.tubes, ends, strict=True) if e > mid]
        eik = [t.bending_stiffness * t.curvature
               for t, e, s in zip(robot.tubes, ends, trans, strict=True) if e > mid and s < mid]
        c = sum(eik) / sum(ei)
        step = np.eye(4)
        phi = c * length
        step[:3, :3] = rx(phi)
        if c == 0.0:
            step[:3, 3] = [0.0, 0.0, length]
        else:
            step[:3, 3] = [0.0, -(1.0 - math.cos(phi)) / c, math.sin(phi) / c]
        g = g @ step
    return g


def check_shape_consistency(robot, q, wrench, shape, *, accurate=True):
    """Invariants every solved shape obeys, computed from its own outputs (with ``accurate``,
    also those that hold only up to the integration error: orthonormal R, global equilibrium)."""
    n = robot.n
    w = np.zeros(6) if wrench is None else np.asarray(wrench, float)
    F, L = w[:3], w[3:]
    ends = q[1::2] + robot.lengths
    assert shape.residual <= 1e-10
    assert math.isfinite(shape.bc_condition) and shape.bc_condition >= 1.0
    for arr in (shape.positions, shape.rotations, shape.theta, shape.torsion, shape.moment,
                shape.y_u0):
        assert np.all(np.isfinite(arr))
    assert shape.s[0] == 0.0 and shape.s[-1] == pytest.approx(ends[0], abs=1e-15)
    assert np.all(np.diff(shape.s) >= 0.0)
    np.testing.assert_allclose(shape.positions[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(shape.tip[:3, 3], shape.positions[-1], atol=0)
    np.testing.assert_allclose(shape.tip[:3, :3], shape.rotations[-1], atol=0)
    np.testing.assert_allclose(shape.tip[3], [0, 0, 0, 1], atol=0)
    if accurate:
        # the fixed-step scheme does not keep R orthonormal: the drift is of the size of its
        # truncation error
        eye = np.broadcast_to(np.eye(3), shape.rotations.shape)
        np.testing.assert_allclose(np.einsum("nji,njk->nik", shape.rotations, shape.rotations),
                                   eye, atol=1e-6)
    # eq. initial_cond
    yu = shape.y_u0
    alpha, beta = q[0::2], q[1::2]
    np.testing.assert_allclose(shape.rotations[0], rz(alpha[0] - beta[0] * yu[0]), atol=1e-14)
    np.testing.assert_allclose(shape.torsion[0], yu[:n], atol=1e-14)
    np.testing.assert_allclose(shape.moment[0, :2], yu[n:], atol=1e-18)
    if n > 1:
        theta0 = alpha[1:] - alpha[0] - (beta[1:] * yu[1:n] - beta[0] * yu[0])
        np.testing.assert_allclose(shape.theta[0], theta0, atol=1e-12)
    # eq. boundary_definition, from the returned path
    R = shape.rotations[-1]
    rtl = R.T @ L
    gj = np.array([t.torsional_stiffness for t in robot.tubes])
    ei = np.array([t.bending_stiffness for t in robot.tubes])
    assert gj[0] * shape.torsion[-1, 0] == pytest.approx(rtl[2], abs=1e-9 * gj[0])
    for i in range(1, n):  # u_iz(s_e,i) = 0: sample at the tube's end
        k = int(np.argmin(np.abs(shape.s - ends[i])))
        assert abs(shape.s[k] - ends[i]) < 1e-12
        assert abs(shape.torsion[k, i]) <= 1e-9
    np.testing.assert_allclose(shape.moment[-1, :2], rtl[:2], atol=1e-9 * ei.sum())
    if not accurate:
        return
    # global equilibrium of the whole robot: m(0) = L + p_tip x F (world frame)
    m0 = shape.rotations[0] @ np.array([yu[n], yu[n + 1], gj @ yu[:n]])
    # (tolerance: the tip-position error times |F|, plus round-off of the moments)
    tol = TIP_TOL * np.linalg.norm(F) + 1e-8 * np.linalg.norm(L) + 1e-12
    np.testing.assert_allclose(m0, L + np.cross(shape.tip_position, F), rtol=0, atol=tol)


# --------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("axial", [False, True])
def test_straight_tubes_stay_on_the_axis(seed, axial):
    """(a) Tubes straight where exposed: the tip is at s_e,1 on the z axis; an axial tip torque
    twists tube 1 over its whole length l_1 (from its base at beta_1: eq. initial_cond)."""
    robot = straight(paper_robot())
    rng = np.random.default_rng(seed)
    q = robot.random_q(rng)
    s_e1 = q[1] + robot.lengths[0]
    lz = 2e-4 if axial else 0.0
    wrench = [0.0, 0.0, 0.1 if axial else 0.0, 0.0, 0.0, lz]  # an axial force does nothing
    shape = robot.solve(q, wrench)
    check_shape_consistency(robot, q, wrench, shape)
    np.testing.assert_allclose(shape.tip_position, [0.0, 0.0, s_e1], atol=1e-12)
    np.testing.assert_allclose(shape.positions[:, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(shape.positions[:, 2], shape.s, atol=1e-12)
    twist = lz / robot.tubes[0].torsional_stiffness
    np.testing.assert_allclose(shape.tip[:3, :3], rz(q[0] + robot.lengths[0] * twist),
                               atol=1e-10)
    np.testing.assert_allclose(shape.torsion[:, 0], twist, atol=1e-10)
    np.testing.assert_allclose(shape.torsion[:, 1:], 0.0, atol=1e-10)


@pytest.mark.parametrize(("gamma", "alpha"), [(0.03, 0.0), (0.03, 2.5), (0.1, -1.0),
                                              (0.2, 0.7)])
def test_single_curved_tube_is_a_circular_arc(gamma, alpha):
    """(b) One curved tube: straight up to max(0, s_t), then an arc of curvature kappa in the
    plane spanned by e3 and Rz(alpha) e2 (the curved section starts behind the base plane for
    gamma = 30 mm: only s >= 0 is curved)."""
    t1 = paper_robot().tubes[0]
    robot = Robot((t1,))
    q = robot.q_from([alpha], [gamma])
    s_t = q[1] + t1.straight_length
    a = max(0.0, s_t)
    arc = gamma - a
    kappa = t1.curvature
    expected = rz(alpha) @ np.array([0.0, -(1.0 - math.cos(kappa * arc)) / kappa,
                                     a + math.sin(kappa * arc) / kappa])
    shape = robot.solve(q)
    check_shape_consistency(robot, q, None, shape)
    assert np.linalg.norm(shape.tip_position - expected) <= TIP_TOL
    # in the bending plane exactly: no torsion appears
    normal = rz(alpha) @ np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(shape.positions @ normal, 0.0, atol=1e-14)
    np.testing.assert_allclose(shape.torsion, 0.0, atol=1e-12)
    exact = fine(robot).solve(q)
    assert np.linalg.norm(exact.tip_position - expected) <= EXACT_TOL
    np.testing.assert_allclose(exact.tip[:3, :3], rz(alpha) @ rx(kappa * arc), atol=1e-9)


def test_one_curved_tube_exposed_beyond_straight_outer_tubes():
    """(b) Tube 1's curved section lies beyond the straight tubes 2 and 3: their alphas do not
    matter and the tip is the arc of tube 1 alone."""
    base = paper_robot()
    t1, t2, t3 = base.tubes
    robot = dataclasses.replace(base, tubes=(t1, dataclasses.replace(t2, curvature=0.0),
                                             dataclasses.replace(t3, curvature=0.0)))
    gamma = [0.06, 0.03, 0.05]  # s_e = [0.14, 0.08, 0.05]; s_t,1 = 0.10 >= s_e,2
    kappa, arc = t1.curvature, t1.curved_length
    tips = []
    for alpha in ([0.4, 0.0, 0.0], [0.4, 2.0, -1.5], [0.4, -3.0, 1.0]):
        q = robot.q_from(alpha, gamma)
        expected = rz(0.4) @ np.array([0.0, -(1.0 - math.cos(kappa * arc)) / kappa,
                                       0.10 + math.sin(kappa * arc) / kappa])
        shape = robot.solve(q)
        check_shape_consistency(robot, q, None, shape)
        assert np.linalg.norm(shape.tip_position - expected) <= TIP_TOL
        exact = fine(robot).solve(q)
        assert np.linalg.norm(exact.tip_position - expected) <= EXACT_TOL
        tips.append(exact.tip_position)
    np.testing.assert_allclose(tips[1], tips[0], atol=1e-12)
    np.testing.assert_allclose(tips[2], tips[0], atol=1e-12)


@pytest.mark.parametrize("gamma", [
    [0.01, 0.015, 0.08],  # all three curved sections overlap on [0.065, 0.08]
    [0.03, 0.03, 0.06],  # pairwise overlaps
    [0.02, 0.025, 0.03],  # s_t,3 = -0.02: tube 3's curvature is clipped at s = 0
    [0.035, 0.045, 0.12],
    [0.01, 0.01, 0.149],
])
@pytest.mark.parametrize("alpha", [0.0, 0.7, -2.5])
def test_equal_alphas_give_planar_stiffness_weighted_arcs(gamma, alpha):
    """(c) Equal alphas: no torsional coupling, planar arcs of curvature
    sum(E I kappa) / sum(E I) over the tubes present on each piece."""
    robot = paper_robot()
    q = robot.q_from([alpha] * 3, gamma)
    expected = planar_tip(robot, q)
    shape = robot.solve(q)
    check_shape_consistency(robot, q, None, shape)
    assert np.linalg.norm(shape.tip_position - expected[:3, 3]) <= TIP_TOL
    normal = rz(alpha) @ np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(shape.positions @ normal, 0.0, atol=1e-14)
    np.testing.assert_allclose(shape.theta, 0.0, atol=1e-12)
    np.testing.assert_allclose(shape.torsion, 0.0, atol=1e-12)
    exact = fine(robot).solve(q)
    assert np.linalg.norm(exact.tip_position - expected[:3, 3]) <= EXACT_TOL
    np.testing.assert_allclose(exact.tip[:3, :3], expected[:3, :3], atol=1e-9)


def test_equal_alphas_curvature_is_the_weighted_mean():
    """(c) The backbone curvature |p''| on the three-tube overlap is the weighted mean."""
    robot = paper_robot()
    q = robot.q_from([0.3] * 3, [0.01, 0.015, 0.08])  # all three curved on [0.065, 0.08]
    shape = fine(robot).solve(q)
    ei = np.array([t.bending_stiffness for t in robot.tubes])
    kappa = np.array([t.curvature for t in robot.tubes])
    expected = ei @ kappa / ei.sum()
    z = shape.rotations[:, :, 2]
    inside = (shape.s > 0.066) & (shape.s < 0.079)
    ds = np.diff(shape.s)
    dz = np.diff(z, axis=0)
    mid = 0.5 * (shape.s[1:] + shape.s[:-1])
    keep = (mid > 0.066) & (mid < 0.079) & (ds > 0)
    curvature = np.linalg.norm(dz[keep], axis=1) / ds[keep]
    assert inside.sum() > 5
    np.testing.assert_allclose(curvature, expected, rtol=1e-6)


@pytest.mark.parametrize(("alpha", "phi"), [(0.0, 0.0), (0.4, 1.0), (-2.0, 2.5)])
def test_small_tip_force_on_a_straight_cantilever(alpha, phi):
    """(d) Small tip force on a straight cantilever clamped at s = 0: F L^3 / (3 E I).

    Tolerance: the elastica's tip deflection differs from the linear beam formula by a
    relative O(k^2), k = F L^2 / (E I) (the tip slope is k / 2). With k = 1e-3 that is
    ~1e-7 relative for any O(1) coefficient, so rtol 1e-5 leaves a factor 100 of margin; the
    RK4 error of this nearly straight rod is far smaller. The force direction is in the world
    frame: the deflection is along F whatever alpha is, and the tip shortens by the
    second-order 0.6 delta^2 / L of the cubic deflection curve.
    """
    t = dataclasses.replace(paper_robot().tubes[0], curvature=0.0)
    robot = Robot((t,))
    length = 0.1
    q = robot.q_from([alpha], [length])
    ei = t.bending_stiffness
    k = 1e-3
    f = k * ei / length**2
    direction = np.array([math.cos(phi), math.sin(phi), 0.0])
    wrench = np.r_[f * direction, 0.0, 0.0, 0.0]
    shape = robot.solve(q, wrench)
    check_shape_consistency(robot, q, wrench, shape)
    delta = f * length**3 / (3.0 * ei)
    tip = shape.tip_position
    assert tip @ direction == pytest.approx(delta, rel=1e-5)
    assert abs(tip @ np.array([-direction[1], direction[0], 0.0])) <= 1e-12
    assert tip[2] == pytest.approx(length - 0.6 * delta**2 / length, abs=0.05 * delta**2 / length)


def test_small_tip_force_on_a_stepped_straight_cantilever():
    """(d) Three straight tubes: the bending stiffness steps down at each tube end; by the
    unit-load method delta = F sum_k (1 / EI_k) int_k (L - s)^2 ds (same tolerance argument,
    k = F L^2 / E I_1 = 1e-3 on the softest section)."""
    robot = straight(paper_robot())
    gamma = [0.03, 0.04, 0.08]
    q = robot.q_from([0.2, -1.0, 2.0], gamma)
    ends = q[1::2] + robot.lengths  # [0.15, 0.12, 0.08]
    ei = np.array([t.bending_stiffness for t in robot.tubes])
    length = ends[0]
    f = 1e-3 * ei[0] / length**2
    wrench = [0.0, f, 0.0, 0.0, 0.0, 0.0]
    bounds = [0.0, ends[2], ends[1], ends[0]]
    stiff = [ei.sum(), ei[:2].sum(), ei[0]]
    delta = f * sum(((length - a) ** 3 - (length - b) ** 3) / 3.0 / e
                    for a, b, e in zip(bounds[:-1], bounds[1:], stiff, strict=True))
    shape = robot.solve(q, wrench)
    check_shape_consistency(robot, q, wrench, shape)
    assert shape.tip_position[1] == pytest.approx(delta, rel=1e-5)
    assert abs(shape.tip_position[0]) <= 1e-12


@pytest.mark.parametrize("axis", [0.0, 1.2, -2.2])
def test_tip_moment_bends_a_straight_tube_into_an_exact_arc(axis):
    """A pure tip moment L (world frame, perpendicular to the rod) gives a constant internal
    moment and an exact circular arc of curvature |L| / E I about the axis of L (nonlinear,
    no small-deflection assumption)."""
    t = dataclasses.replace(paper_robot().tubes[0], curvature=0.0)
    robot = Robot((t,))
    length = 0.1
    q = robot.q_from([0.3], [length])
    c = 5.0  # 1/m: a 0.5 rad bend
    n = np.array([math.cos(axis), math.sin(axis), 0.0])
    wrench = np.r_[0.0, 0.0, 0.0, c * t.bending_stiffness * n]
    e3 = np.array([0.0, 0.0, 1.0])
    expected = (math.sin(c * length) / c) * e3 + ((1.0 - math.cos(c * length)) / c) * np.cross(
        n, e3)
    shape = robot.solve(q, wrench)
    check_shape_consistency(robot, q, wrench, shape)
    assert np.linalg.norm(shape.tip_position - expected) <= TIP_TOL
    exact = fine(robot).solve(q, wrench)
    assert np.linalg.norm(exact.tip_position - expected) <= EXACT_TOL


# --------------------------------------------------------------------------- reference
def reference_cases():
    """20 configurations of the paper robot (fixed seed): alphas in [-pi, pi], exposed
    lengths in [10, 200] mm with the curved sections of tubes 2 and 3 always overlapping
    (gamma_2 < l_c,2) and, in half of them, those of tubes 1 and 2 too (gamma_1 < l_c,1);
    every other configuration has a tip wrench of up to 0.25 N and 5e-3 N m."""
    robot = paper_robot()
    rng = np.random.default_rng(20240611)
    cases = []
    for k in range(20):
        g1 = rng.uniform(0.010, 0.035) if k % 4 < 2 else rng.uniform(0.010, 0.200)
        gamma = np.array([g1, rng.uniform(0.010, 0.045), rng.uniform(0.010, 0.150)])
        q = robot.q_from(rng.uniform(-math.pi, math.pi, 3), gamma)
        wrench = None
        if k % 2:
            f = rng.normal(size=3)
            m = rng.normal(size=3)
            f *= 0.25 * rng.uniform(0.2, 1.0) / np.linalg.norm(f)
            m *= 5e-3 * rng.uniform(0.2, 1.0) / np.linalg.norm(m)
            wrench = np.r_[f, m]
        cases.append((q, wrench))
    return cases


@pytest.fixture(scope="module")
def reference_results():
    robot = paper_robot()
    out = []
    for q, wrench in reference_cases():
        shape = robot.solve(q, wrench)  # a ConvergenceError here fails the test: a bug
        tip, yu = reference_tip(robot, q, wrench, shape.y_u0)
        out.append((q, wrench, shape, tip, yu))
    return out


def test_tip_agrees_with_scipy_reference(reference_results):
    errors = []
    for q, wrench, shape, tip, _ in reference_results:
        err = np.linalg.norm(shape.tip_position - tip[:3, 3])
        rot = np.abs(shape.tip[:3, :3] - tip[:3, :3]).max()
        errors.append(err)
        assert err <= TIP_TOL, (q, wrench, err)
        assert rot <= 1e-5, (q, wrench, rot)
    print(f"max tip error vs reference: {max(errors):.3g} m")


def test_reference_cases_couple_torsion(reference_results):
    """The configurations are not degenerate: torsion is present and the tips are bent."""
    for _, _, shape, _, _ in reference_results:
        assert np.abs(shape.torsion).max() > 0.05
        assert np.linalg.norm(shape.tip_position[:2]) > 1e-3


def test_reference_shapes_are_consistent(reference_results):
    robot = paper_robot()
    for q, wrench, shape, _, _ in reference_results:
        check_shape_consistency(robot, q, wrench, shape)


# --------------------------------------------------------------------------- convergence order
@pytest.mark.parametrize("loaded", [False, True])
def test_fixed_step_convergence_order(loaded):
    """The sixth-order scheme: the tip error against a fine solution falls ~64x per doubling
    of the step count (RK4's would fall 16x).

    The configuration's segment lengths (30, 40, 10, 30, 10, 30 mm) are multiples of UNIT, so
    every segment's step count doubles exactly."""
    base = paper_robot()
    q = base.q_from([0.3, 2.0, -1.0], [0.03, 0.04, 0.08])
    wrench = np.array([0.1, -0.05, 0.02, 1e-3, -2e-3, 5e-4]) if loaded else None
    best = refined(base, 64).solve(q, wrench)
    tip, _ = reference_tip(base, q, wrench, best.y_u0)
    assert np.linalg.norm(best.tip_position - tip[:3, 3]) <= 1e-10  # the fine one is right
    errors = []
    for k in (1, 2, 4):
        shape = refined(base, k).solve(q, wrench, guess=best)
        errors.append(np.linalg.norm(shape.tip_position - best.tip_position))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios >= 40.0) & (ratios <= 90.0)), (errors, ratios)


# --------------------------------------------------------------------------- warm starts
@pytest.mark.parametrize("loaded", [False, True])
def test_warm_start_from_a_neighbour(loaded):
    robot = paper_robot()
    q = robot.q_from([0.3, 2.0, -1.0], [0.03, 0.04, 0.08])
    wrench = np.array([0.1, -0.05, 0.02, 1e-3, -2e-3, 5e-4]) if loaded else None
    prev = robot.solve(q, wrench)
    q2 = q + np.array([0.01, -0.5e-3, -0.01, 0.5e-3, 0.01, -0.5e-3])
    warm = robot.solve(q2, wrench, guess=prev)
    cold = robot.solve(q2, wrench)
    # a Shape guess runs chord iterations with its boundary Jacobian (cheap value-only
    # integrations), a bare y_u0 runs Newton; both converge to the same equilibrium
    # (their costs are compared by `ctrqp bench step`: the evaluation counts of value-only
    # chord integrations and of first-order Newton ones do not compare)
    assert warm.residual <= 1e-10 and warm.method in ("chord", "newton")
    if not loaded:  # a cold unloaded Newton accepts the torsion-reduced start as it is
        assert cold.method == "newton" and cold.iterations == 0
    np.testing.assert_allclose(warm.tip_position, cold.tip_position, rtol=0, atol=1e-10)
    again = robot.solve(q2, wrench, guess=prev.y_u0)
    assert again.method == "newton" and again.iterations <= 3
    np.testing.assert_allclose(again.tip_position, warm.tip_position, rtol=0, atol=1e-10)
    # the chord solve's exact boundary Jacobian is computed on demand
    np.testing.assert_allclose(warm.bc_jacobian, again.bc_jacobian, rtol=1e-6,
                               atol=1e-9 * np.abs(again.bc_jacobian).max())
    same = robot.solve(q2, wrench, guess=warm)  # the same problem: its solution is returned
    assert same is warm
    nearly = robot.solve(q2 + 1e-12, wrench, guess=warm)  # from the solution: nothing to do
    assert nearly.iterations <= 1
    np.testing.assert_allclose(nearly.tip_position, warm.tip_position, rtol=0, atol=1e-10)


def test_warm_unloaded_solves_start_from_the_reduced_problem():
    """An unloaded warm solve starts from the torsion-reduced problem's solution found by
    Newton from the neighbour's torsions: on the unloaded, twisted cases of the honest set
    it is accepted at once, on the cold solve's equilibrium; by Newton where the Jacobi test
    follows (its integration keeps the fields), else by the chord iterations, the same
    shape bit for bit."""
    from ctrqp.bench.sets import honest_cases, overlapping
    from ctrqp.mechanics.stages import reduced_start

    robot = paper_robot()
    cases = [c for c in honest_cases(robot, 40, 0) if not np.any(c.wrench)]
    twisted = [c for c in cases if overlapping(robot, c.q)]
    assert len(twisted) >= 10
    same = 0
    for c in twisted:
        prev = robot.solve(c.previous)
        warm = robot.solve(c.q, guess=prev)  # the test follows: Newton keeps its fields
        assert (warm.method, warm.iterations) == ("newton", 0)
        loop = robot.solve(c.q, guess=prev, check_stability=False)  # the loop's warm start
        assert (loop.method, loop.iterations) == ("chord", 0)
        np.testing.assert_array_equal(loop.positions, warm.positions)
        np.testing.assert_array_equal(loop.y_u0, warm.y_u0)
        assert loop.residual == warm.residual
        assert loop.jacobi_test.index == warm.jacobi_test.index
        assert warm.residual <= 1e-10 and not np.any(warm.y_u0[robot.n:])
        cold = robot.solve(c.q)
        if np.allclose(cold.y_u0, warm.y_u0, rtol=0, atol=1e-6):  # the same equilibrium
            np.testing.assert_allclose(warm.tip_position, cold.tip_position, rtol=0,
                                       atol=1e-10)
            same += 1
    assert same >= len(twisted) - 1  # (all 15 of this set)
    straight = next(c.q for c in cases if not overlapping(robot, c.q))  # nothing twists
    np.testing.assert_array_equal(reduced_start(robot, straight, np.ones(5)), np.zeros(5))
    far = np.array([1e200, -1e200, 1e200, 0.3, -0.2])  # the reduced integration overflows
    np.testing.assert_array_equal(reduced_start(robot, twisted[0].q, far), far)


def test_a_failed_newton_from_the_reduced_start_is_not_repeated(monkeypatch):
    """Where Newton from the reduced start of an unloaded, tested warm solve fails (here the
    guess's unknowns overflow the reduced integration, which then returns them), the solve goes
    on to the stages after Newton without a second Newton from that Newton's last iterate:
    as many Newton solves start from the guess as after the chord's failure (whose stage 1
    starts there), and both end on the cold solve's equilibrium (the branch is lost)."""
    from ctrqp.bench.sets import honest_cases, overlapping
    from ctrqp.mechanics import core

    robot = paper_robot()
    case = next(c for c in honest_cases(robot, 6, 0)
                if not np.any(c.wrench) and overlapping(robot, c.q))
    q = case.q
    far = np.array([1e200, -1e200, 1e200, 0.3, -0.2])
    guess = dataclasses.replace(robot.solve(case.previous), y_u0=far)
    starts = []
    newton = core.newton

    def counted(tp, q_, w, yu0, *args):
        starts.append(yu0.copy())
        return newton(tp, q_, w, yu0, *args)

    monkeypatch.setattr(core, "newton", counted)
    shape = robot.solve(q, guess=guess)
    tested = sum(np.array_equal(s, far) for s in starts)
    starts.clear()
    chord = robot.solve(q, guess=guess, check_stability=False)  # chord, then stage 1's Newton
    assert tested == sum(np.array_equal(s, far) for s in starts) >= 1
    assert shape.method == chord.method == "cold-fallback"
    np.testing.assert_array_equal(shape.y_u0, chord.y_u0)
    monkeypatch.setattr(core, "newton", newton)
    np.testing.assert_allclose(shape.tip_position, robot.solve(q).tip_position, rtol=0,
                               atol=1e-10)


def test_warm_loaded_solves_start_from_the_tangent_of_computed_kinematics():
    """A shape whose kinematics were computed keeps the first pass's exact ``B_u`` and ``B_x =
    d b / d [q, w]``: a loaded warm start from it begins at the tangent predictor (first-order
    accurate: halving the step quarters its error) with the exact ``B_u``. On the loaded
    cases of the honest set it lands on the plain warm start's equilibrium, with fewer chord
    iterations and fewer Newton fallbacks."""
    from ctrqp.bench.sets import honest_cases
    from ctrqp.derivatives import kinematics_at

    robot = paper_robot()
    cases = [c for c in honest_cases(robot, 40, 0) if np.any(c.wrench)]
    plain_cost = tangent_cost = plain_newton = tangent_newton = 0
    for c in cases:
        prev = robot.solve(c.previous, c.wrench)
        plain = robot.solve(c.q, c.wrench, guess=prev, check_stability=False)
        assert prev.warm_matrix is prev.chord_matrix  # nothing kept yet
        kinematics_at(prev)
        np.testing.assert_array_equal(prev.warm_matrix, prev.bc_jacobian)
        tangent = robot.solve(c.q, c.wrench, guess=prev, check_stability=False)
        np.testing.assert_allclose(tangent.tip_position, plain.tip_position, rtol=0,
                                   atol=1e-10)
        plain_cost += plain.rhs_evaluations
        tangent_cost += tangent.rhs_evaluations
        plain_newton += plain.method != "chord"
        tangent_newton += tangent.method != "chord"
    assert tangent_cost < plain_cost and tangent_newton < plain_newton, (  # 33873 / 36323, 2 / 4
        tangent_cost, plain_cost, tangent_newton, plain_newton)
    c = cases[0]
    prev = robot.solve(c.previous, c.wrench)
    assert not prev.keeps_tangent
    kinematics_at(prev)
    assert prev.keeps_tangent
    errors = []
    for h in (1.0, 0.5, 0.25):
        q = prev.q + h * (c.q - prev.q)
        exact = robot.solve(q, c.wrench, guess=prev).y_u0
        errors.append(np.abs(prev.predicted_y_u0(q, c.wrench) - exact).max())
        assert errors[-1] < 0.1 * np.abs(prev.y_u0 - exact).max()
    assert 3.0 < errors[0] / errors[1] < 5.0 and 3.0 < errors[1] / errors[2] < 5.0, errors
    fresh = robot.solve(c.previous, c.wrench)
    fresh.with_boundary_derivatives(np.zeros((5, 5)), np.zeros((5, 12)))  # singular B_u
    np.testing.assert_array_equal(fresh.predicted_y_u0(c.q, c.wrench), fresh.y_u0)


def test_cold_solve_is_deterministic():
    robot = paper_robot()
    q = robot.q_from([0.3, 2.0, -1.0], [0.03, 0.04, 0.08])
    w = np.array([0.1, -0.05, 0.02, 1e-3, -2e-3, 5e-4])
    a, b = robot.solve(q, w), robot.solve(q, w)
    np.testing.assert_array_equal(a.tip, b.tip)
    np.testing.assert_array_equal(a.y_u0, b.y_u0)


# --------------------------------------------------------------------------- several equilibria
SNAP_GAMMA = [0.03, 0.04, 0.08]  # s_e = [0.15, 0.12, 0.08] m


def _branch(robot, alpha2_start, count=12):
    """Warm-started path alpha_2: alpha2_start -> pi (tubes 1 and 3 at alpha = 0)."""
    shape = None
    for a2 in np.linspace(alpha2_start, math.pi, count):
        shape = robot.solve(robot.q_from([0.0, a2, 0.0], SNAP_GAMMA), guess=shape)
        assert shape.residual <= 1e-10
    return shape


def test_several_equilibria_tube_2_rotated_by_pi():
    robot = paper_robot()
    q = robot.q_from([0.0, math.pi, 0.0], SNAP_GAMMA)
    with pytest.warns(UnstableEquilibriumWarning):  # Newton from zero: the untwisted state
        cold = robot.solve(q, fallbacks=False)
    assert not cold.stable
    from_below = _branch(robot, 0.0)  # alpha_2 increasing to pi
    from_above = _branch(robot, 2.0 * math.pi)  # alpha_2 decreasing to pi (same robot pose)
    shapes = {"cold": cold, "from below": from_below, "from above": from_above}
    for name, shape in shapes.items():
        assert shape.residual <= 1e-10, name
        assert math.isfinite(shape.bc_condition), name
        check_shape_consistency(robot, q, None, shape)
        # each is a genuine equilibrium of the independent reference, on the same branch
        tip, _ = reference_tip(robot, q, None, shape.y_u0)
        assert np.linalg.norm(tip[:3, 3] - shape.tip_position) <= TIP_TOL, name
    # the two paths end on different (mirror) equilibria, about 2 cm apart
    gap = np.linalg.norm(from_below.tip_position - from_above.tip_position)
    assert gap > 5e-3, gap
    np.testing.assert_allclose(from_below.tip_position * [-1, 1, 1], from_above.tip_position,
                               atol=1e-9)
    # the cold solve (deterministic zero guess) reaches a third, untwisted equilibrium
    for shape in (from_below, from_above):
        assert np.linalg.norm(cold.tip_position - shape.tip_position) > 5e-3
    # the default cold solve prefers a stable equilibrium: one of the two mirror ones
    preferred = robot.solve(q)
    assert preferred.stable and preferred.method == "stable-search"
    assert min(np.linalg.norm(preferred.tip_position - s.tip_position)
               for s in (from_below, from_above)) < 1e-9
    # warm starts follow the branch they are given
    for shape in (from_below, from_above):
        again = robot.solve(q, guess=shape)
        np.testing.assert_allclose(again.tip_position, shape.tip_position, atol=1e-12)
        q_near = robot.q_from([0.0, math.pi + 0.02, 0.0], SNAP_GAMMA)
        near = robot.solve(q_near, guess=shape)
        assert np.linalg.norm(near.tip_position - shape.tip_position) < 0.2 * gap


# --------------------------------------------------------------------------- failures
@pytest.mark.parametrize("wrench", [
    [1e3, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, -1e3, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0, 1e2],
])
def test_absurd_wrench_converges_or_raises_convergence_error(wrench):
    """A solve either converges (warning of a compressive load far beyond the Euler load and
    of an unstable equilibrium where they apply) or names its residual."""
    robot = paper_robot()
    q = robot.q_from([0.3, 2.0, -1.0], [0.03, 0.04, 0.08])
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            shape = robot.solve(q, wrench)
    except ConvergenceError as err:
        assert not math.isnan(err.residual)
        assert err.residual > 1e-10
        assert "residual" in str(err)
        np.testing.assert_array_equal(err.q, q)
        np.testing.assert_array_equal(err.wrench, wrench)
        return
    kinds = {type(w.message) for w in caught}
    assert (CompressiveLoadWarning in kinds) == (wrench[2] < 0.0)
    assert (UnstableEquilibriumWarning in kinds) == (not shape.stable)
    check_shape_consistency(robot, q, wrench, shape, accurate=False)


# Cold solves of the paper robot that fail at loads within the range, although an
# equilibrium exists: warm-started from y_u0 found by the SciPy reference (random restarts of
# ``reference.solve``), ctrqp converges there itself in 2-3 Newton steps.
HARD_LOADED = [
    (np.array([1.80388328, -0.35754771, -1.93763219, -0.1556529, 1.89981005, -0.04433983]),
     np.array([-8.50393179e-02, 1.49097034e-01, -1.81764653e-01, 2.95387641e-03,
               -6.48081912e-05, -4.03366013e-03]),
     np.array([-7.6309138415779456, -0.76739614597476946, 0.67060623807004316,
               -2.2998595374776353e-03, -3.5158325434228366e-02])),
    (np.array([2.93212631, -0.31973763, -0.26339389, -0.18454505, 2.12039548, -0.05940128]),
     np.array([-2.27197354e-01, 4.47585985e-02, -9.42232991e-02, 4.87792861e-03,
               6.83590236e-07, 1.09809472e-03]),
     np.array([-7.8080046742263809, -0.91377636638772086, -4.2738165938913445e-04,
               -1.8276475499081762e-02, -4.0520715662033087e-02])),
]


@pytest.mark.parametrize("case", range(len(HARD_LOADED)))
def test_cold_solve_finds_an_existing_equilibrium_under_load(case):
    # BUG (ctrqp.mechanics.shooting, reported): for these configurations (|F| = 0.25 N,
    # |L| = 5e-3 N m, the maximum) the cold solve raises ConvergenceError (best
    # residual ~0.09 and ~1 1/m after Newton, load continuation and SciPy root) although an
    # equilibrium exists: the warm start below converges and the SciPy reference agrees. The
    # unloaded branch that load continuation follows ends at a fold (snap-through) at about
    # 40 % / 70 % of the load. Reproduction:
    #   robot = paper_robot(); q, w, _ = HARD_LOADED[0]; robot.solve(q, w)
    #   -> ConvergenceError: ... best scaled boundary residual 0.0946 1/m
    robot = paper_robot()
    q, wrench, yu = HARD_LOADED[case]
    warm = robot.solve(q, wrench, guess=yu)  # the equilibrium exists
    tip, _ = reference_tip(robot, q, wrench, warm.y_u0)
    assert np.linalg.norm(tip[:3, 3] - warm.tip_position) <= TIP_TOL
    cold = robot.solve(q, wrench)
    check_shape_consistency(robot, q, wrench, cold)



@pytest.mark.parametrize("dims", [4, 5, 6])
def test_multistart_halton_is_scipys_without_importing_scipy_stats(dims):
    """Stage 7's quasi-random starts (:func:`ctrqp.mechanics.folds.halton`) are SciPy's
    unscrambled Halton points bit for bit (2, 3 and 4 tubes: n + 2 unknowns), and computing
    them in a fresh process does not import ``scipy.stats``."""
    import subprocess
    import sys

    from scipy.stats import qmc

    from ctrqp.mechanics.folds import halton

    ours = halton(257, dims)
    np.testing.assert_array_equal(ours, qmc.Halton(d=dims, scramble=False).random(257))
    assert not ours.flags.writeable
    code = ("import sys, ctrqp; from ctrqp.mechanics.folds import multistart_starts; "
            "s = multistart_starts(ctrqp.paper_robot(), 256); "
            "print(s.shape, 'scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out[-1] == "False" and "".join(out[:-1]) == "(256,5)"


def test_load_continuation_stays_on_the_loaded_branch():
    """A cold solve under load follows the branch of the unloaded equilibrium: here a full
    increment of the 0.25 N load lands on an unstable equilibrium of another branch, which
    the continuation refuses (``stages.STABLE_INCREMENT``), so the solve ends by continuation
    (not by the stage-8 search it needed before) at the equilibrium that a quasi-static
    loading reaches (100 warm solves from the unloaded shape)."""
    robot = paper_robot()
    q = np.array([2.8189476143269747, -0.2595066280405716, -1.1822978560010347,
                  -0.12675273673362036, -0.4817541292647971, -0.11981765421925131])
    w = np.array([0.0, 0.0, -0.25, 0.0, 0.0, 0.0])
    cold = robot.solve(q, w)
    assert cold.method == "continuation" and cold.stable
    shape = robot.solve(q)
    for lam in np.linspace(0.0, 1.0, 101)[1:]:
        shape = robot.solve(q, lam * w, guess=shape)
    np.testing.assert_allclose(cold.y_u0, shape.y_u0, atol=1e-8)


@pytest.mark.parametrize("loaded", [False, True])
def test_shape_arrays_are_the_path_and_the_torsional_moment(loaded):
    """A shape's backbone arrays are the integrator's path rows, and its moment's z
    component is ``G sum_i J_i u_iz`` over the tubes present at each sample (NumPy)."""
    from ctrqp.mechanics import core

    robot = paper_robot()
    q = robot.q_from(alpha=[0.4, 2.0, -1.0], gamma=[0.06, 0.05, 0.04])
    w = np.array([0.1, -0.05, 0.2, 1e-3, 0.0, 2e-3]) if loaded else np.zeros(6)
    shape = robot.solve(q, w)
    tp = robot.tube_table
    path = core.evaluate(tp, shape.q, shape.wrench, shape.y_u0, np.zeros((17, 0)), 0,
                         np.zeros(0), robot.max_step)[3]
    n = robot.n
    np.testing.assert_array_equal(shape.s, path[:, 0])
    np.testing.assert_array_equal(shape.rotations, path[:, 1:10].reshape(-1, 3, 3))
    np.testing.assert_array_equal(shape.positions, path[:, 10:13])
    np.testing.assert_array_equal(shape.theta, path[:, 13:12 + n])
    np.testing.assert_array_equal(shape.torsion, path[:, 12 + n:12 + 2 * n])
    np.testing.assert_array_equal(shape.moment[:, :2], path[:, 12 + 2 * n:])
    ends = shape.q[1::2] + robot.lengths
    present = shape.s[:, None] <= ends[None, :] + 1e-15
    m_z = np.sum(present * tp[None, :, 1] * shape.torsion, axis=1)
    np.testing.assert_array_equal(shape.moment[:, 2], m_z)
    assert present[-1].sum() == 1 and present[0].all()
