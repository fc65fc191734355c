"""Solid obstacles (signed distances and normals) and the obstacle barrier."""

from __future__ import annotations

import numpy as np
import pytest

from ctrqp.configuration import Configuration
from ctrqp.control import simulate
from ctrqp.errors import SceneError
from ctrqp.scene import Capsule, Cuboid, PointCloud, Sphere, Trajectory, clearance
from ctrqp.solvers import QP
from ctrqp.tasks import JointLimits, ObstacleAvoidance, TipPosition

SOLIDS = [Cuboid([0.01, -0.02, 0.1], [0.006, 0.004, 0.008], spacing=5e-4),
          Sphere([0.0, 0.01, 0.12], 0.003, spacing=5e-4),
          Capsule([0.0, 0.0, 0.1], [0.01, 0.005, 0.11], 0.002, spacing=5e-4)]


@pytest.mark.parametrize("solid", SOLIDS, ids=lambda o: type(o).__name__)
def test_signed_distance_and_normal(solid):
    """The normal is the gradient of the signed distance (central differences), the distance
    of an outside point matches its surface samples, and inside points are negative."""
    rng = np.random.default_rng(0)
    center = solid.points.mean(axis=0)
    X = center + rng.normal(scale=0.006, size=(300, 3))
    d, n = solid.nearest(X)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    h = 1e-7
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        grad = (solid.distance(X + e) - solid.distance(X - e)) / (2 * h)
        smooth = np.abs(grad - n[:, k]) < 1e-5
        assert np.mean(smooth) > 0.95  # away from edges, where the gradient jumps
    outside = d > 2e-3
    brute = np.min(np.linalg.norm(X[outside, None] - solid.points[None], axis=2), axis=1)
    np.testing.assert_allclose(d[outside], brute, atol=5e-4)  # the samples' spacing
    assert np.all(solid.distance(center[None]) < 0)


def test_point_cloud_takes_its_spacing_as_margin():
    cloud = PointCloud([[0, 0, 0], [0.001, 0, 0]], spacing=0.001)
    np.testing.assert_allclose(cloud.distance([[0, 0.002, 0]]), [0.0015])
    with pytest.raises(SceneError):
        PointCloud([[0, 0, 0]], spacing=-1.0)
    with pytest.raises(SceneError):
        Sphere([0, 0, 0], 0.0)
    with pytest.raises(SceneError):
        Capsule([0, 0, 0], [0, 0, 0], 0.001)


def test_barrier_rows(robot, smooth_configs):
    cfg = Configuration(robot, robot.q_from(*smooth_configs[0]))
    j = len(cfg.shape.s) // 2
    p = cfg.shape.positions[j]
    side = np.cross(cfg.shape.rotations[j][:, 2], [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    ball = Sphere(p + 0.004 * side, 0.002)
    task = ObstacleAvoidance([ball], threshold=0.005, speed=0.0, mode="barrier", count=2)
    pts = task.barrier(cfg.shape)
    assert 1 <= len(pts) <= 2
    kin = cfg.kinematics(points=task.points(cfg.shape))
    ineq = task.inequality(kin, 0.5)
    assert ineq.names[0] == "obstacle:barrier0"
    d, n = ball.nearest(task.body_point(kin, pts[0]).position[None])
    assert ineq.h[0] == pytest.approx(d[0] / 0.5)
    np.testing.assert_allclose(ineq.G[0], -(n[0] @ task.body_point(kin, pts[0]).Jp))
    assert ObstacleAvoidance(ball, threshold=0.005, speed=0, mode="inequality").mode == "barrier"


def test_the_barrier_holds_along_a_run(robot):
    """The tip is pulled past a ball beside the body: the QP with the barrier slides around it
    and every step keeps the clearance."""
    q0 = robot.q_from(np.deg2rad([0.0, 40.0, -20.0]), [0.05, 0.06, 0.05])
    cfg = Configuration(robot, q0)
    j = int(0.7 * len(cfg.shape.s))
    t = cfg.shape.rotations[j][:, 2]
    side = np.cross(t, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    ball = Sphere(cfg.shape.positions[j] + 0.0035 * side, 0.002)
    path = Trajectory.line(cfg.tip, cfg.tip + 0.01 * side, 20)
    barrier = ObstacleAvoidance([ball], threshold=0.004, speed=0.0, mode="barrier",
                                safety_distance=2e-4, count=3)
    res = simulate(robot, q0, path, [TipPosition(), JointLimits(robot), barrier], QP(),
                   obstacles=[ball])
    assert res.completed
    assert res.metrics()["min_obstacle_distance"] >= -1e-5
    free = simulate(robot, q0, path, [TipPosition(), JointLimits(robot)], QP(),
                    obstacles=[ball])
    assert free.metrics()["min_obstacle_distance"] < 0.0  # without it the body goes through
    assert clearance(robot.solve(res.q[-1]), [ball])[0] >= -1e-5
