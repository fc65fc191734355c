"""Configuration: the state a control loop passes on (shape, cached kinematics, integrate)."""

from __future__ import annotations

import numpy as np
import pytest

import ctrqp
from ctrqp.configuration import Configuration, body_point
from ctrqp.errors import ConfigurationError, ConvergenceError
from ctrqp.solvers import QP, RR, TSGP
from ctrqp.tasks import JointLimits, Manipulability, TipPosition


@pytest.fixture(scope="module")
def cfg(robot, smooth_configs):
    alpha, gamma = smooth_configs[0]
    return Configuration(robot, robot.q_from(alpha, gamma), [0.0, 0.0, -0.1, 0.0, 0.0, 0.0])


def test_holds_the_solved_shape(robot, cfg):
    shape = robot.solve(cfg.q, cfg.wrench)
    np.testing.assert_array_equal(cfg.shape.tip, shape.tip)
    np.testing.assert_array_equal(cfg.tip, shape.tip_position)
    assert cfg.robot is robot
    with pytest.raises(ConfigurationError):
        Configuration(robot, np.zeros(5))
    with pytest.raises(ConfigurationError):
        Configuration(robot, cfg.q, [0.0, np.nan, 0, 0, 0, 0])


def test_kinematics_are_cached_and_reused_for_less(robot, cfg):
    full = cfg.kinematics(hessians=True, points=[0.05, 0.08])
    assert cfg.kinematics(hessians=True, points=[0.05, 0.08]) is full
    assert cfg.kinematics() is full
    assert cfg.kinematics(points=[0.08]) is full
    assert cfg.kinematics(points=[0.08 + 1e-12]) is full  # the same point within tolerance
    other = cfg.kinematics(points=[0.03])  # a point it lacks: computed
    assert other is not full and not other.hessians
    ref = robot.kinematics(cfg.q, cfg.wrench, hessians=True, points=[0.05, 0.08])
    np.testing.assert_array_equal(full.J, ref.J)
    np.testing.assert_array_equal(full.dJ, ref.dJ)
    np.testing.assert_array_equal(body_point(full, 0.05).Jp, ref.point_Jp[0])


def test_body_point_lookup(cfg):
    kin = cfg.kinematics(points=[0.05])
    assert body_point(kin, 0.05).s == pytest.approx(0.05)
    np.testing.assert_array_equal(body_point(kin, cfg.shape.length).J, kin.J)  # the tip
    with pytest.raises(ConfigurationError, match=r"no body point at s = 0\.07"):
        body_point(kin, 0.07)


def test_integrate_follows_the_branch(robot, cfg):
    qdot = np.array([0.01, 0.001, -0.02, 0.0005, 0.0, -0.001])
    nxt = cfg.integrate(qdot, 0.5)
    np.testing.assert_array_equal(nxt.q, cfg.q + 0.5 * qdot)
    np.testing.assert_array_equal(nxt.wrench, cfg.wrench)
    warm = robot.solve(cfg.q + 0.5 * qdot, cfg.wrench, guess=cfg.shape)
    np.testing.assert_array_equal(nxt.shape.y_u0, warm.y_u0)
    cfg.kinematics()
    predicted = cfg.integrate(qdot, 0.5, predict=True)  # from the tangent: the same branch
    start = cfg.predicted(0.5 * qdot, np.zeros(6))
    np.testing.assert_array_equal(predicted.shape.y_u0, robot.solve(
        cfg.q + 0.5 * qdot, cfg.wrench, guess=cfg.shape, start=start).y_u0)
    np.testing.assert_allclose(predicted.tip, nxt.tip, rtol=0, atol=1e-9)


def test_tangent_predictor_is_first_order_along_the_branch(robot, cfg):
    fresh = Configuration(robot, cfg.q, cfg.wrench)
    dq = np.array([0.02, 0.001, -0.03, 0.0005, 0.01, -0.001])
    assert fresh.predicted(dq, np.zeros(6)) is None  # no kinematics yet: plain warm start
    kin = fresh.kinematics()
    assert kin.dyu_dx.shape == (robot.n + 2, robot.dof + 6)
    errors = []
    for t in (1.0, 0.5):
        exact = robot.solve(cfg.q + t * dq, cfg.wrench, guess=fresh.shape).y_u0
        errors.append((np.max(np.abs(fresh.predicted(t * dq, np.zeros(6)) - exact)),
                       np.max(np.abs(fresh.shape.y_u0 - exact))))
    (e1, d1), (e2, d2) = errors
    assert e1 < 0.25 * d1 and e2 < 0.1 * d2  # far nearer than the previous solution
    assert 2.5 < e1 / e2 < 6.0  # second-order error: halving the step quarters it
    w2 = cfg.wrench + np.array([0.0, 0.01, 0.0, 0.0, 0.0, 0.0])
    exact = robot.solve(cfg.q, w2, guess=fresh.shape).y_u0
    assert (np.max(np.abs(fresh.predicted(np.zeros(robot.dof), w2 - cfg.wrench) - exact))
            < 0.2 * np.max(np.abs(fresh.shape.y_u0 - exact)))
    np.testing.assert_allclose(fresh.with_wrench(w2, predict=True).tip,
                               robot.solve(cfg.q, w2).tip_position, rtol=0, atol=1e-9)
    with pytest.raises(ConfigurationError, match="start needs a Shape"):
        robot.solve(cfg.q, cfg.wrench, start=fresh.shape.y_u0)
    with pytest.raises(ConfigurationError, match="start must be"):
        robot.solve(cfg.q, cfg.wrench, guess=fresh.shape, start=np.zeros(3))


def test_integrate_names_the_limit_before_solving(robot, cfg):
    qdot = np.zeros(robot.dof)
    qdot[5] = -0.07  # beta_3 back by 35 mm: gamma_3 below its 10 mm limit
    with pytest.raises(ConfigurationError, match=r"gamma_3 .* outside its limits"):
        cfg.integrate(qdot, 0.5)
    qdot[5] = 1.0  # beta_3 past the constraint plane
    with pytest.raises(ConfigurationError, match=r"beta_3 .* > 0"):
        cfg.integrate(qdot, 0.5)
    for bad in ([np.nan] * 6, np.zeros(5)):
        with pytest.raises(ConfigurationError, match="qdot"):
            cfg.integrate(bad, 0.5)
    with pytest.raises(ConfigurationError, match="dt"):
        cfg.integrate(np.zeros(6), 0.0)


def test_with_wrench(robot, cfg):
    unloaded = cfg.with_wrench(None)
    np.testing.assert_array_equal(unloaded.wrench, np.zeros(6))
    np.testing.assert_array_equal(unloaded.q, cfg.q)
    np.testing.assert_allclose(unloaded.tip, robot.solve(cfg.q).tip_position, atol=1e-12)


def test_no_equilibrium_is_a_convergence_error(robot, cfg):
    with pytest.raises(ConvergenceError):
        Configuration(robot, cfg.q, [0.0, 0.0, 0.0, 0.0, 0.0, 1e3])


def test_solvers_accept_configurations(robot, cfg):
    """``solve(cfg, ...)`` computes what the stack needs and equals ``solve(kin, ...)``."""
    stack = [TipPosition(cfg.tip + np.array([0.001, 0.0, 0.0])), JointLimits(robot),
             Manipulability("vmi", gain=0.5)]
    kin = robot.kinematics(cfg.q, cfg.wrench, hessians=True)
    for solver in (TSGP(), RR(), QP()):
        np.testing.assert_array_equal(solver.solve(cfg, stack, 0.5).qdot,
                                      solver.solve(kin, stack, 0.5).qdot)
    with pytest.raises(ConfigurationError, match="Configuration or Kinematics"):
        TSGP().solve(3.0, stack, 0.5)


def test_ten_line_loop_tracks_a_line(robot):
    """The README's loop, written by hand."""
    q0 = robot.q_from([0.0, 0.7, -0.4], [0.05, 0.06, 0.05])
    cfg = Configuration(robot, q0)
    tip = TipPosition()
    stack = [tip, JointLimits(robot)]
    targets = cfg.tip + np.linspace(0, 1, 6)[1:, None] * np.array([0.003, 0.0, 0.0])
    for target in targets:
        tip.set_target(target)
        out = RR().solve(cfg, stack, 0.5)
        cfg = cfg.integrate(out.qdot, 0.5)
        assert np.linalg.norm(cfg.tip - target) < 2e-5
    assert isinstance(cfg, ctrqp.Configuration)
