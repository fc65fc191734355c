"""Tests of the task objects (ctrqp.tasks): rows, weights, gradients, bounds and geometry.

Real kinematics of the paper robot at a few configurations (module-scoped), synthetic shapes
where geometry is checked against closed forms.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import ctrqp
from ctrqp import manipulability as mi
from ctrqp.derivatives import kinematics_at
from ctrqp.errors import ConfigurationError, TaskDefinitionError
from ctrqp.scenario import load_scenario
from ctrqp.scene import Sphere
from ctrqp.scene.queries import (
    REFINE_SPACING,
    barrier_minima,
    barrier_points,
    clearance,
    densified,
    refined,
)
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
    stack_points,
)
from ctrqp.weights import joint_limit_weights, joint_limit_weights_derivative


@pytest.fixture(scope="module")
def kins(robot, smooth_configs):
    out = []
    for alpha, gamma in smooth_configs:
        q = robot.q_from(alpha=alpha, gamma=gamma)
        out.append(robot.kinematics(q, hessians=True, points=[0.03, 0.08]))
    return out


@pytest.fixture(scope="module")
def kin(kins):
    return kins[0]


def straight_shape(length=0.1, samples=41):
    """A synthetic straight backbone along z with identity frames (enough for geometry)."""
    s = np.linspace(0.0, length, samples)
    pos = np.zeros((samples, 3))
    pos[:, 2] = s
    rot = np.repeat(np.eye(3)[None], samples, axis=0)
    return SimpleNamespace(s=s, positions=pos, rotations=rot, length=length)


# --------------------------------------------------------------------------- tip tracking
def test_tip_position_rows_are_the_paper_form(kin):
    target = kin.shape.tip_position + np.array([0.002, -0.001, 0.0005])
    for gain, dt in [(1.0, 0.5), (0.3, 0.1)]:
        eq = TipPosition(target, gain=gain).equality(kin, dt)
        np.testing.assert_array_equal(eq.A, kin.Jp)
        np.testing.assert_allclose(eq.b, gain * (target - kin.shape.tip_position) / dt)
        assert eq.names == ("tip:x", "tip:y", "tip:z")


def test_tip_orientation_rows(kin):
    R = kin.shape.tip[:3, :3]
    task = TipPosition(kin.shape.tip_position, orientation=R)
    eq = task.equality(kin, 0.5)
    assert eq.A.shape == (6, kin.J.shape[1])
    np.testing.assert_array_equal(eq.A[3:], kin.J[3:])
    np.testing.assert_allclose(eq.b, 0.0, atol=1e-12)
    # a small rotation about x of the target: b_rot = angle e_x / dt in the world frame
    Rd = Rotation.from_rotvec([0.01, 0.0, 0.0]).as_matrix() @ R
    task.set_target(kin.shape.tip_position, Rd)
    eq = task.equality(kin, 0.5)
    np.testing.assert_allclose(eq.b[3:], [0.02, 0.0, 0.0], atol=1e-12)
    task.set_target(kin.shape.tip_position)  # a new position keeps the orientation
    assert task.equality(kin, 0.5).A.shape[0] == 6
    task.set_target(kin.shape.tip_position, None)
    assert task.equality(kin, 0.5).A.shape[0] == 3


def test_tip_step_reduces_the_error(robot, kins):
    """A dead-beat step lands on the target up to second order: the relative miss shrinks
    with the step (quadratic convergence of the first-order rows)."""
    from ctrqp.solvers import TSGP

    for kin in kins:
        misses = []
        for d in (0.002, 0.0005):
            target = kin.shape.tip_position + np.array([d, 0.0, 0.0])
            qdot = TSGP().solve(kin, [TipPosition(target)], dt=0.5)
            after = robot.solve(kin.q + 0.5 * np.asarray(qdot), guess=kin.shape)
            misses.append(np.linalg.norm(target - after.tip_position) / d)
        assert misses[1] < 0.1
        assert misses[1] < 0.5 * misses[0]


@pytest.mark.parametrize("gain", [0.0, -0.1, 1.5, float("nan"), "fast"])
def test_tip_rejects_bad_gain(gain):
    with pytest.raises(TaskDefinitionError):
        TipPosition([0.0, 0.0, 0.1], gain=gain)


@pytest.mark.parametrize("target", [[0.0, 0.1], [0.0, np.nan, 0.1], "x"])
def test_tip_rejects_bad_target(target):
    with pytest.raises(TaskDefinitionError):
        TipPosition(target)


def test_tip_rejects_bad_orientation_and_missing_target(kin):
    with pytest.raises(TaskDefinitionError):
        TipPosition([0, 0, 0.1], orientation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(TaskDefinitionError):
        TipPosition([0, 0, 0.1], orientation=np.ones((3, 3)))
    with pytest.raises(TaskDefinitionError, match="no target"):
        TipPosition().equality(kin, 0.5)
    with pytest.raises(ConfigurationError):
        TipPosition([0, 0, 0.1]).equality(kin, 0.0)


# --------------------------------------------------------------------------- body points
def test_body_velocity_rows_use_the_point_jacobian(kin):
    task = BodyVelocity(0.08, [0.0, 0.001, 0.0], angular=[0.0, 0.0, 0.01])
    eq = task.equality(kin, 0.5)
    j = int(np.flatnonzero(np.isclose(kin.points, 0.08))[0])
    np.testing.assert_array_equal(eq.A[:3], kin.point_Jp[j])
    np.testing.assert_array_equal(eq.A[3:], kin.point_J[j][3:])
    np.testing.assert_array_equal(eq.b, [0.0, 0.001, 0.0, 0.0, 0.0, 0.01])


def test_body_point_lookup(kin):
    with pytest.raises(ConfigurationError, match="no body point"):
        Task.body_point(kin, 0.05)
    tip = Task.body_point(kin, kin.shape.length)  # the tip is always available
    np.testing.assert_array_equal(tip.Jp, kin.Jp)
    np.testing.assert_allclose(tip.position, kin.shape.tip_position)


def test_body_velocity_validation():
    with pytest.raises(TaskDefinitionError):
        BodyVelocity(0.05)
    with pytest.raises(TaskDefinitionError):
        BodyVelocity(-0.01, [0, 0, 0])
    with pytest.raises(TaskDefinitionError):
        BodyVelocity(0.05, [0, 0])


def test_prepare_gathers_points_and_hessians(robot):
    q = robot.q_from(alpha=[0.0, 2.0, -1.0], gamma=[0.06, 0.05, 0.04])
    stack = [TipPosition([0, 0, 0.1]), BodyVelocity(0.05, [0, 0, 0]),
             BodyVelocity(0.05 + 1e-12, [0, 0, 0], name="body2"),
             BodyVelocity(0.1, [0, 0, 0], name="body3")]
    kin = prepare(robot, q, stack)
    np.testing.assert_allclose(kin.points, [0.05, 0.1])
    assert not kin.hessians
    kin = prepare(robot, q, [*stack, Manipulability("vmi")], guess=kin.shape)
    assert kin.hessians
    with pytest.raises(TaskDefinitionError, match="entry 0 is not a task"):
        stack_points(kin.shape, [object()])


# --------------------------------------------------------------------------- joint limits
def test_joint_limit_weight_is_the_paper_weight(robot, kins):
    task = JointLimits(robot)
    for kin in kins:
        np.testing.assert_array_equal(task.weight(kin), np.diag(joint_limit_weights(robot,
                                                                                    kin.q)))
    assert JointLimits(robot, adaptive=False).weight(kins[0]) is None
    assert JointLimits(robot, hard=False).inequality(kins[0], 0.5) is None


def _step_feasible(robot, q, qdot, dt, margin, ordering=False):
    """Direct check of the limits after a step, per constraint, as booleans."""
    q1 = q + dt * qdot
    ends = q1[1::2] + robot.lengths
    gamma = ends.copy()
    gamma[:-1] -= ends[1:]
    lo, hi = robot.gamma_limits
    upper = hi - margin
    if ordering:
        span = robot.lengths - np.r_[robot.lengths[1:], 0.0]
        upper = np.minimum(upper, span - margin)
        return np.all(gamma <= upper + 1e-12) and np.all(gamma >= lo + margin - 1e-12)
    return (np.all(gamma <= upper + 1e-12) and np.all(gamma >= lo + margin - 1e-12)
            and np.all(q1[1::2] <= -margin + 1e-12))


@pytest.mark.parametrize("ordering", [False, True])
def test_hard_limits_are_exactly_the_step_constraints(robot, ordering):
    """From a configuration farther than ``margin`` from every limit, G qdot <= h holds iff
    the step keeps every gamma (and beta, or the base order) ``margin`` inside its limits."""
    rng = np.random.default_rng(1)
    margin, dt = 2e-3, 0.5
    task = JointLimits(robot, margin=margin, ordering=ordering)
    counts = {True: 0, False: 0}
    for _ in range(40):
        q = robot.random_q(rng, gamma_range=(0.02, 0.19))
        if np.min(task.space.slack(q)) <= margin:
            continue
        ineq = task.inequality(SimpleNamespace(q=q), dt)
        for _ in range(25):
            qdot = rng.normal(scale=0.1, size=robot.dof)
            lhs = np.all(ineq.G @ qdot <= ineq.h + 1e-12)
            assert lhs == _step_feasible(robot, q, qdot, dt, margin, ordering)
            counts[bool(lhs)] += 1
    assert min(counts.values()) > 50  # feasible and infeasible steps both occur


def test_hard_limits_never_ask_to_move_back(robot):
    """Inside the margin the rows allow standing still (q-dot = 0), no more."""
    q = robot.q_from(alpha=[0, 0, 0], gamma=[0.01005, 0.05, 0.05])  # 50 um from gamma_1 min
    ineq = JointLimits(robot, margin=1e-4).inequality(SimpleNamespace(q=q), 0.5)
    assert np.all(ineq.h >= 0.0)
    i = ineq.names.index("joint_limits:gamma_1_min")
    assert ineq.h[i] == 0.0


def test_hard_limit_names_and_gain(robot):
    q = robot.q_from(alpha=[0, 0, 0], gamma=[0.05, 0.05, 0.05])
    free = JointLimits(robot, gain=0.5, margin=0.0, ordering=False)
    ineq = free.inequality(SimpleNamespace(q=q), 0.5)
    assert "joint_limits:gamma_1_max" in ineq.names and "joint_limits:beta_3_max" in ineq.names
    i = ineq.names.index("joint_limits:gamma_2_min")
    assert ineq.h[i] == pytest.approx(0.5 * (0.05 - 0.010) / 0.5)
    ordered = JointLimits(robot, gain=0.5, margin=0.0).inequality(SimpleNamespace(q=q), 0.5)
    i = ordered.names.index("joint_limits:gamma_2_max")  # the base order: 0.15 m < 0.2 m
    assert ordered.h[i] == pytest.approx(0.5 * (0.15 - 0.05) / 0.5)
    assert not any("beta" in nm for nm in ordered.names)  # implied by the order


@pytest.mark.parametrize("kwargs", [{"margin": -1e-3}, {"margin": 0.1}, {"gain": 0.0},
                                    {"adaptive": False, "hard": False}])
def test_joint_limits_validation(robot, kwargs):
    with pytest.raises(TaskDefinitionError):
        JointLimits(robot, **kwargs)
    with pytest.raises(TaskDefinitionError):
        JointLimits("robot")


def test_joint_limits_wrong_robot(robot, kin):
    small = ctrqp.Robot(robot.tubes[:2])
    with pytest.raises(ConfigurationError):
        JointLimits(small).inequality(kin, 0.5)


# --------------------------------------------------------------------------- velocity limits
def test_velocity_limits(kin):
    ineq = VelocityLimits(rotation=0.5, translation=0.01).inequality(kin, 0.5)
    np.testing.assert_array_equal(ineq.ub, [0.5, 0.01] * 3)
    np.testing.assert_array_equal(ineq.lb, [-0.5, -0.01] * 3)
    ineq = VelocityLimits(translation=0.01).inequality(kin, 0.5)
    assert np.all(np.isinf(ineq.ub[0::2]))
    ineq = VelocityLimits(limits=[1, 2, 3, 4, 5, 6]).inequality(kin, 0.5)
    np.testing.assert_array_equal(ineq.ub, [1, 2, 3, 4, 5, 6])
    with pytest.raises(ConfigurationError):
        VelocityLimits(limits=[1, 2]).inequality(kin, 0.5)


@pytest.mark.parametrize("kwargs", [{}, {"rotation": 0.0}, {"translation": -1.0},
                                    {"limits": [1, 2, 3]}, {"limits": [1, 0]},
                                    {"limits": [1, 1], "rotation": 1.0}])
def test_velocity_limits_validation(kwargs):
    with pytest.raises(TaskDefinitionError):
        VelocityLimits(**kwargs)


# --------------------------------------------------------------------------- obstacles
def test_obstacle_closest_point_on_a_straight_backbone():
    shape = straight_shape()
    cloud = np.array([[0.01, 0.0, 0.05], [0.03, 0.0, 0.02], [0.0, 0.05, 0.09]])
    task = ObstacleAvoidance(cloud, threshold=0.02, speed=0.001)
    c = task.closest(shape)
    assert c.s == pytest.approx(0.05)
    assert c.distance == pytest.approx(0.01)
    np.testing.assert_allclose(c.k, [-1.0, 0.0, 0.0])
    np.testing.assert_allclose(c.tangent, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(c.rho, np.cross([0, 0, 1], [-1, 0, 0]))
    assert c.active
    assert task.points(shape) == [pytest.approx(0.05)]
    far = ObstacleAvoidance(cloud, threshold=0.005, speed=0.001)
    assert not far.closest(shape).active
    assert far.points(shape) == []


def test_obstacle_closest_point_matches_brute_force(kins):
    rng = np.random.default_rng(3)
    for kin in kins:
        shape = kin.shape
        cloud = shape.positions[len(shape.s) // 2] + rng.normal(scale=0.01, size=(200, 3))
        task = ObstacleAvoidance(cloud, threshold=0.05, speed=0.001, count=3)
        c = task.closest(shape)
        s, P, _ = refined(shape, 1e-9, shape.s[-1], REFINE_SPACING / 4)  # everywhere, finer
        d = np.linalg.norm(P[:, None, :] - cloud[None], axis=2)
        i, j = np.unravel_index(np.argmin(d), d.shape)
        assert abs(c.distance - d[i, j]) <= REFINE_SPACING**2 / (8 * d[i, j])
        assert abs(c.s - s[i]) <= REFINE_SPACING
        np.testing.assert_allclose(c.obstacle_point, cloud[j])
        np.testing.assert_allclose(c.k, (c.position - cloud[j]) / c.distance)
        assert abs(c.rho @ c.k) < 1e-12 and abs(c.rho @ c.tangent) < 1e-12
        assert np.linalg.norm(c.rho) == pytest.approx(1.0)
        contacts = task.contacts(shape)
        assert [x.distance for x in contacts] == sorted(x.distance for x in contacts)


def test_the_densified_backbone_is_the_solved_one_between_samples(kins):
    """Hermite in-betweens with the exact tangents agree with body points integrated at the
    same arc lengths (to the interpolation's h^4 error), tangents to 1e-4 rad."""
    for kin in kins:
        shape = kin.shape
        s, P, T = densified(shape)
        inner = np.flatnonzero(~np.isin(s, shape.s))[::5]
        exact = kinematics_at(shape, points=s[inner])
        np.testing.assert_allclose(P[inner], exact.point_positions, atol=1e-7)
        np.testing.assert_allclose(T[inner], exact.point_rotations[:, :, 2], atol=1e-4)


def test_refined_minima_bound_the_distance_error():
    """Minima are refined to REFINE_SPACING around the densified grid's: a straight backbone
    sampled every 2.5 mm passing a point at 1 mm finds it within spacing^2 / (8 d) (the
    densified grid alone, 0.625 mm apart, is 0.05 mm off), and so do the clearance and the
    barrier's points against a sphere."""
    shape = straight_shape(0.1, 41)
    x, P, T = refined(shape, 0.0501, 0.0507)
    assert x[0] == 0.0501 and x[-1] == 0.0507 and np.max(np.diff(x)) <= REFINE_SPACING
    np.testing.assert_allclose(P[:, 2], x)
    np.testing.assert_allclose(T, np.tile([0.0, 0.0, 1.0], (len(x), 1)))
    d, z = 1e-3, 0.05031
    bound = REFINE_SPACING**2 / (8 * d) + 1e-15
    c = ObstacleAvoidance(np.array([[d, 0.0, z]]), threshold=0.003, speed=0.001).closest(shape)
    assert 0.0 <= c.distance - d <= bound and abs(c.s - z) <= REFINE_SPACING / 2
    ball = Sphere([d + 0.002, 0.0, z], 0.002)
    dist, at, _ = clearance(shape, [ball])
    assert 0.0 <= dist - d <= bound and abs(at - z) <= REFINE_SPACING / 2
    assert abs(barrier_points(shape, [ball], 1)[0] - z) <= REFINE_SPACING / 2
    (at_min, d_min), = barrier_minima(shape, [ball], 1)
    assert at_min == barrier_points(shape, [ball], 1)[0] and 0.0 <= d_min - d <= bound
    # the barrier takes that refined distance against its threshold
    for threshold, near in ((d_min * (1 + 1e-9), [at_min]), (d_min * (1 - 1e-9), [])):
        task = ObstacleAvoidance([ball], threshold=threshold, speed=0.001, mode="barrier")
        assert task.barrier(shape) == near


def test_densified_backbone_skips_a_repeated_sample(kins):
    """A sample repeated at one arc length (an empty segment) adds nothing and no NaN."""
    shape = kins[0].shape
    k = len(shape.s) // 2
    twice = SimpleNamespace(s=np.insert(shape.s, k, shape.s[k]),
                            positions=np.insert(shape.positions, k, shape.positions[k], axis=0),
                            rotations=np.insert(shape.rotations, k, shape.rotations[k], axis=0))
    with np.errstate(all="raise"):
        got = densified(twice)
    for a, b in zip(got, densified(shape), strict=True):
        np.testing.assert_array_equal(a, b)


def test_obstacle_rows_and_inequality(robot, kin):
    shape = kin.shape
    s_mid = shape.s[len(shape.s) // 2]
    point = shape.positions[len(shape.s) // 2]
    R = shape.rotations[len(shape.s) // 2]
    normal = np.cross(R[:, 2], [0.0, 0.0, 1.0])
    normal /= np.linalg.norm(normal)
    cloud = point - 0.004 * normal + 1e-4 * np.random.default_rng(0).normal(size=(30, 3))
    task = ObstacleAvoidance(cloud, threshold=0.01, speed=0.002, mode="both",
                             safety_distance=0.001, approach_gain=0.5)
    kin2 = prepare(robot, kin.q, [task], guess=shape)
    c = task.closest(kin2.shape)
    assert c.active and c.s == pytest.approx(s_mid, abs=0.01)
    Jv = Task.body_point(kin2, c.s).Jp
    eq = task.equality(kin2, 0.5)
    np.testing.assert_allclose(eq.A, np.vstack([c.rho @ Jv, c.k @ Jv]))
    np.testing.assert_array_equal(eq.b, [0.002, 0.0])
    ineq = task.inequality(kin2, 0.5)
    np.testing.assert_allclose(ineq.G[0], -(c.k @ Jv))
    assert ineq.h[0] == pytest.approx(0.5 * (c.distance - 0.001) / 0.5)
    only_ineq = ObstacleAvoidance(cloud, threshold=0.01, speed=0.0, mode="inequality")
    assert only_ineq.equality(kin2, 0.5) is None
    only_eq = ObstacleAvoidance(cloud, threshold=0.01, speed=0.0)
    assert only_eq.inequality(kin2, 0.5) is None


@pytest.mark.parametrize("kwargs", [
    {"threshold": 0.0, "speed": 0.0}, {"threshold": 0.01, "speed": np.nan},
    {"threshold": 0.01, "speed": 0.0, "mode": "soft"},
    {"threshold": 0.01, "speed": 0.0, "safety_distance": 0.02},
    {"threshold": 0.01, "speed": 0.0, "count": 0},
    {"threshold": 0.01, "speed": 0.0, "approach_gain": 2.0}])
def test_obstacle_validation(kwargs):
    with pytest.raises(TaskDefinitionError):
        ObstacleAvoidance([[0, 0, 0.05]], **kwargs)


@pytest.mark.parametrize("cloud", [[], [[0, 0]], [[0, 0, np.nan]]])
def test_obstacle_rejects_bad_cloud(cloud):
    with pytest.raises(TaskDefinitionError):
        ObstacleAvoidance(cloud, threshold=0.01, speed=0.0)


# --------------------------------------------------------------------------- manipulability
def test_manipulability_gradients_are_the_index_gradients(robot, kins):
    for kin in kins:
        ob = Manipulability("vmi", gain=0.5).objective(kin)
        ref = mi.vmi(kin.Jp, kin.dJp)
        np.testing.assert_array_equal(ob.gradient, ref.gradient)
        assert ob.value == ref.value and ob.gain == 0.5
        ob = Manipulability("vmi", weighted=True).objective(kin)
        ref = mi.vmi(kin.Jp, kin.dJp, w=joint_limit_weights(robot, kin.q),
                     dw=joint_limit_weights_derivative(robot, kin.q))
        np.testing.assert_allclose(ob.gradient, ref.gradient)
        ob = Manipulability("vmi", jacobian="spatial").objective(kin)
        np.testing.assert_allclose(ob.gradient, mi.vmi(kin.J, kin.dJ).gradient)
        ob = Manipulability("oriented_vmi", direction=[0, 2.0, 0]).objective(kin)
        np.testing.assert_allclose(ob.gradient, mi.oriented_vmi(kin.Jp, [0, 1, 0],
                                                                kin.dJp).gradient)
        ob = Manipulability("compliance", gain=-1.0, direction=[0, 0, -1]).objective(kin)
        ref = mi.oriented_cmi(kin.Cp[:, :3], [0, 0, -1], kin.dCp[:, :3, :])
        np.testing.assert_allclose(ob.gradient, ref.gradient)
        assert ob.gain == -1.0
        ob = Manipulability("cmi").objective(kin)
        np.testing.assert_allclose(ob.gradient, mi.cmi(kin.Cp[:, :3],
                                                       kin.dCp[:, :3, :]).gradient)


def test_vmi_gradient_ascent_increases_the_index(robot, kin):
    """A small step along the objective gradient raises the VMI (sign convention)."""
    ob = Manipulability("vmi").objective(kin)
    step = 1e-3 * ob.gradient / np.linalg.norm(ob.gradient)
    after = robot.kinematics(kin.q + step, guess=kin.shape)
    assert mi.vmi(after.Jp).value > ob.value


def test_compliance_direction_defaults_to_the_load(robot):
    q = robot.q_from(alpha=[0.0, 2.0, -1.0], gamma=[0.06, 0.05, 0.04])
    kin = robot.kinematics(q, [0, 0, -0.25, 0, 0, 0], hessians=True)
    ob = Manipulability("compliance", gain=-1.0).objective(kin)
    ref = mi.oriented_cmi(kin.Cp[:, :3], [0, 0, -1], kin.dCp[:, :3, :])
    np.testing.assert_allclose(ob.gradient, ref.gradient)
    free = robot.kinematics(q, hessians=True)
    with pytest.raises(TaskDefinitionError, match="tip force is zero"):
        Manipulability("compliance").objective(free)


def test_body_vmi_at_the_obstacle_point(robot, kin):
    shape = kin.shape
    j = len(shape.s) // 2
    normal = np.cross(shape.rotations[j][:, 2], [0.0, 0.0, 1.0])
    cloud = (shape.positions[j] - 0.003 * normal / np.linalg.norm(normal))[None]
    obstacle = ObstacleAvoidance(cloud, threshold=0.01, speed=0.001)
    body = Manipulability("body_vmi", obstacle=obstacle)
    kin2 = prepare(robot, kin.q, [obstacle, body], guess=shape)
    c = obstacle.closest(kin2.shape)
    bp = Task.body_point(kin2, c.s)
    ob = body.objective(kin2)
    drho = c.rho_derivative(bp.Jp, bp.J[3:])
    ref = mi.body_vmi([bp.Jp], [c.rho], [1.0], [bp.dJp], drhos=[drho])
    np.testing.assert_allclose(ob.gradient, ref.gradient)
    frozen = Manipulability("body_vmi", obstacle=obstacle, direction_derivative=False)
    ref = mi.body_vmi([bp.Jp], [c.rho], [1.0], [bp.dJp])
    np.testing.assert_allclose(frozen.objective(kin2).gradient, ref.gradient)
    # inactive obstacle: no objective, no point
    far = ObstacleAvoidance(cloud + np.array([1.0, 0, 0]), threshold=0.01, speed=0.001)
    idle = Manipulability("body_vmi", obstacle=far)
    assert idle.points(kin2.shape) == [] and idle.objective(kin2) is None
    # fixed points and directions
    fixed = Manipulability("body_vmi", points=[0.03, 0.08], directions=[[1, 0, 0], [0, 1, 0]],
                           weights=[1.0, 0.5])
    ref = mi.body_vmi([kin.point_Jp[0], kin.point_Jp[1]], [[1, 0, 0], [0, 1, 0]], [1.0, 0.5],
                      [kin.point_dJp[0], kin.point_dJp[1]])
    np.testing.assert_allclose(fixed.objective(kin).gradient, ref.gradient)


def test_body_vmi_gradient_follows_the_turning_direction():
    """At the scenario-2 closest point (the shipped file's start and cube), the objective's
    gradient is that of the recorded index ``mu^d_v(J_v(s), rho(q))`` with ``rho = t x k``
    re-evaluated (central differences, the arc length and the obstacle point held); the
    frozen-``rho`` gradient of eq. grad_mu is not."""
    scn = load_scenario(Path(__file__).resolve().parents[1] / "tasks" / "obstacle.toml")
    obstacle = next(t for t in scn.build_stack("tsgp") if isinstance(t, ObstacleAvoidance))
    body = Manipulability("body_vmi", obstacle=obstacle, active_only=False)
    robot, q = scn.robot, scn.q0
    kin = prepare(robot, q, [obstacle, body])
    c = obstacle.closest(kin.shape)

    def index(qq):
        bp = Task.body_point(robot.kinematics(qq, points=[c.s]), c.s)
        k = bp.position - c.obstacle_point
        r = np.cross(bp.tangent, k / np.linalg.norm(k))
        return mi.oriented_vmi(bp.Jp, r).value

    h = 1e-6
    fd = np.array([(index(q + e) - index(q - e)) / (2 * h) for e in h * np.eye(len(q))])
    grad = body.objective(kin).gradient
    assert np.linalg.norm(grad - fd) <= 2e-4 * np.linalg.norm(fd)  # Hermite vs exact tangent
    frozen = Manipulability("body_vmi", obstacle=obstacle, active_only=False,
                            direction_derivative=False)
    assert np.linalg.norm(frozen.objective(kin).gradient - fd) > 0.5 * np.linalg.norm(fd)
    # no direction to turn: rho = 0 (tangent along k) or a touching point
    Jp = np.ones((3, 6))
    for still in (replace(c, tangent=c.k, rho=np.zeros(3)), replace(c, distance=0.0)):
        np.testing.assert_array_equal(still.rho_derivative(Jp, Jp), np.zeros((3, 6)))


def test_manipulability_needs_hessians(robot):
    q = robot.q_from(alpha=[0.0, 2.0, -1.0], gamma=[0.06, 0.05, 0.04])
    kin = robot.kinematics(q)
    with pytest.raises(ConfigurationError, match="Hessians"):
        Manipulability("vmi").objective(kin)
    assert Manipulability("vmi").needs_hessians


@pytest.mark.parametrize("args,kwargs", [
    (("volume",), {}), (("vmi",), {"gain": np.inf}), (("vmi",), {"gain": "x"}),
    (("oriented_vmi",), {}), (("oriented_vmi",), {"direction": [0, 0, 0]}),
    (("oriented_vmi",), {"direction": [1, 0, 0, 0]}), (("cmi",), {"weighted": True}),
    (("vmi",), {"direction": [1, 0, 0]}), (("vmi",), {"jacobian": "body"}),
    (("body_vmi",), {}), (("body_vmi",), {"obstacle": "wall"}),
    (("body_vmi",), {"points": [0.05], "directions": [[1, 0, 0], [0, 1, 0]]}),
    (("body_vmi",), {"points": [0.05], "directions": [[1, 0, 0]], "weights": [-1.0]}),
    (("vmi",), {"points": [0.05]}), (("vmi",), {"adaptive": "yes"}),
    (("compliance",), {"jacobian": "spatial"})])
def test_manipulability_validation(args, kwargs):
    with pytest.raises(TaskDefinitionError):
        Manipulability(*args, **kwargs)


# --------------------------------------------------------------------------- small types
def test_adaptive_gain_rule():
    rule = AdaptiveGain(ratio=0.5)
    assert rule.gain(10.0, primary_norm=2.0, null_norm=4.0) == pytest.approx(0.25)
    assert rule.gain(0.1, primary_norm=2.0, null_norm=4.0) == pytest.approx(0.1)  # capped
    assert rule.gain(-10.0, primary_norm=2.0, null_norm=4.0) == pytest.approx(-0.25)
    assert rule.gain(10.0, primary_norm=0.0, null_norm=4.0) == 0.0
    assert AdaptiveGain(min_primary=1.0).gain(10.0, 0.0, 4.0) == pytest.approx(0.125)
    assert rule.gain(10.0, 2.0, 0.0) == 0.0
    for bad in [{"ratio": 0.0}, {"ratio": np.nan}, {"min_primary": -1.0}]:
        with pytest.raises(TaskDefinitionError):
            AdaptiveGain(**bad)
    assert Manipulability("vmi", adaptive=True).adaptive == AdaptiveGain()
    assert Manipulability("vmi", adaptive=0.2).adaptive == AdaptiveGain(ratio=0.2)


def test_result_types_validate_shapes():
    with pytest.raises(TaskDefinitionError):
        Equality(np.zeros((2, 6)), np.zeros(3))
    with pytest.raises(TaskDefinitionError):
        Equality(np.zeros((2, 6)), np.zeros(2), names=("a",))
    with pytest.raises(TaskDefinitionError):
        Inequality(G=np.zeros((2, 6)))
    with pytest.raises(TaskDefinitionError):
        Inequality(lb=np.zeros(6), ub=np.zeros(5))
    with pytest.raises(TaskDefinitionError):
        Objective(np.zeros(6), gain=np.nan)
    with pytest.raises(TaskDefinitionError):
        Task(name="")
    eq = Equality([[1.0, 0.0]], [2.0])
    assert eq.A.shape == (1, 2) and eq.names == ("row0",)
