"""Kinks of the forward map (ctrqp.joint_space.Kinks): every named hyperplane is a real kink
of the mechanics (the shape is continuous across it, its Jacobian jumps), crossings are found
from either side, and where two kinks meet the loop slides along both."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ctrqp.configuration import Configuration
from ctrqp.control import control_step, retarget
from ctrqp.errors import CtrqpError
from ctrqp.joint_space import Kinks
from ctrqp.robot import paper_robot
from ctrqp.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def _on_kink(robot, k: int, rng) -> np.ndarray:
    """A configuration within the joint space with ``K_k q + e_k = 0``."""
    K = robot.kinks
    col = int(np.flatnonzero(K.K[k])[0])
    for _ in range(1000):
        q = robot.random_q(rng)
        q[col] -= K.values(q)[k] / K.K[k, col]
        try:
            robot.check_q(q, strict=True)
        except CtrqpError:
            continue
        if abs(K.values(q)[k]) < 1e-15:
            return q
    raise AssertionError(f"no configuration on kink {K.names[k]}")


@pytest.mark.parametrize("k", range(6))
def test_every_kink_is_a_kink_of_the_mechanics(k):
    robot = paper_robot()
    q = _on_kink(robot, k, np.random.default_rng(k))
    K = robot.kinks
    col = int(np.flatnonzero(K.K[k])[0])
    sides = []
    for d in (1e-8, -1e-8):
        qq = q.copy()
        qq[col] += d / K.K[k, col]
        assert np.sign(K.values(qq)[k]) == np.sign(d)
        sides.append(Configuration(robot, qq))
    gap = np.linalg.norm(sides[0].tip - sides[1].tip)
    jump = np.abs(sides[0].kinematics().Jp - sides[1].kinematics().Jp).max()
    assert gap < 1e-6 and jump > 1e-3, (K.names[k], gap, jump)  # 2e-8 apart in q


def test_first_crossing():
    kinks = Kinks(K=np.array([[1.0, 0.0], [0.0, 1.0]]), e=np.array([-1.0, 0.0]),
                  names=("a", "b"))
    q = np.array([0.0, -0.5])
    assert kinks.first_crossing(q, np.array([0.5, 0.0])) is None  # stays short of a
    assert kinks.first_crossing(q, np.array([4.0, 0.0])) == (0.25, 0)
    assert kinks.first_crossing(q, np.array([4.0, 1.0])) == (0.25, 0)  # a before b (0.5)
    assert kinks.first_crossing(q, np.array([0.0, 0.5])) is None  # lands on b: not across
    on_b = np.array([0.0, 0.0])
    assert kinks.first_crossing(on_b, np.array([0.1, 0.0])) is None  # slides along b


def test_a_step_where_two_kinks_meet_tracks():
    """From a configuration of the square repeated 75 times on which the curvature transition
    of tube 3 sits on the constraint plane and tube 1's on tube 2's end (to 1e-16), the plans
    from either side of one kink cross the other: re-planned past each in turn, the step
    zig-zagged between them until its splits ran out and stopped 1.2 mm short."""
    scn = load_scenario(ROOT / "tasks" / "square.toml")
    q = np.array([2.0140956297681454, -0.3243748081142389, -2.122005610006876,
                  -0.124374808114239, -4.053432586093877, -0.1])
    assert abs(scn.robot.kinks.values(q)[5]) == 0.0
    spec = scn.controller("tsgp")
    stack = scn.build_stack(spec)
    target = scn.trajectory.points[49]
    retarget(stack, target)
    step = control_step(Configuration(scn.robot, q, scn.wrench), stack, spec.make(), scn.dt)
    assert np.linalg.norm(step.configuration.tip - target) < 1e-4
