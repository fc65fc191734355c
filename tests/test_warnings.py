"""Named warnings for suspect results: a compressive load far beyond the Euler load, joint
velocities far beyond the stack's limits, a trajectory that moves beyond one step's reach,
unstable equilibria in a run -- each raised once, with numbers that say why."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from ctrqp import CtrqpWarning, paper_robot
from ctrqp.errors import (
    CompressiveLoadWarning,
    JointSpeedWarning,
    TargetReachWarning,
    UnstableEquilibriumWarning,
)
from ctrqp.mechanics.loads import EULER_FACTOR, euler_load
from ctrqp.scene import Trajectory
from ctrqp.simulation import simulate
from ctrqp.solvers import QP, RR
from ctrqp.tasks import JointLimits, TipPosition, VelocityLimits

Q = dict(alpha=[0.0, 0.0, 0.0], gamma=[0.06, 0.06, 0.06])


@pytest.fixture(scope="module")
def robot():
    return paper_robot()


def test_euler_load_of_a_single_column_is_the_closed_form(robot):
    ei = robot.tube_table[:, 0].sum()
    assert euler_load(robot, 0.2) == pytest.approx(math.pi**2 * ei / (4 * 0.2**2), rel=1e-14)
    assert 0.5 < euler_load(robot, 0.18) < 1.5  # about 1 N for the paper robot at 180 mm


def test_a_compressive_load_far_beyond_the_euler_load_warns(robot):
    q = robot.q_from(Q["alpha"], Q["gamma"])
    limit = euler_load(robot, 0.18)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CompressiveLoadWarning)
        warnings.simplefilter("ignore", UnstableEquilibriumWarning)  # buckled, maybe
        robot.solve(q, [0, 0, -0.5 * EULER_FACTOR * limit, 0, 0, 0])  # below: silent
        robot.solve(q, [0, 0, 5.0, 0, 0, 0])  # pulling: silent
    with pytest.warns(CompressiveLoadWarning, match=r"100 N is \d+ times the Euler load"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnstableEquilibriumWarning)
            robot.solve(q, [0, 0, -100.0, 0, 0, 0])
    assert issubclass(CompressiveLoadWarning, CtrqpWarning)


def _run(robot, solver, points, stack_extra=()):
    q0 = robot.q_from(Q["alpha"], Q["gamma"])
    tip = robot.solve(q0).tip_position
    traj = Trajectory(tip + np.asarray(points))
    stack = [TipPosition(), JointLimits(robot), *stack_extra]
    return simulate(robot, q0, traj, stack, solver, raise_on_failure=False)


def test_joint_speeds_beyond_the_limits_warn_once_and_limit_safe_controllers_keep_them(robot):
    points = [[0.0, 0.0, 2e-4 * (k + 1)] for k in range(4)]
    limits = VelocityLimits(rotation=0.01, translation=1e-4)
    with pytest.warns(JointSpeedWarning, match=r"rr on scenario: .* times their limits") as rec:
        res = _run(robot, RR(limits=False), points, [limits])  # the paper's form
    assert len([w for w in rec if w.category is JointSpeedWarning]) == 1
    assert res.speed_ratio.max() > 2.0
    with warnings.catch_warnings():
        warnings.simplefilter("error", JointSpeedWarning)
        slow = [[0.0, 0.0, 5e-5 * (k + 1)] for k in range(4)]  # reachable within the limits
        for solver in (RR(), QP("clarabel")):
            kept = _run(robot, solver, slow, [limits])
            assert kept.completed, kept.error
            assert kept.speed_ratio.max() <= 1.0 + 1e-6


def test_a_trajectory_beyond_one_steps_reach_warns(robot):
    with warnings.catch_warnings():
        warnings.simplefilter("error", TargetReachWarning)
        fine = _run(robot, RR(), [[0.0, 0.0, 0.001 * (k + 1)] for k in range(3)])
    assert np.all(fine.target_distance <= fine.step_reach)
    with pytest.warns(TargetReachWarning, match=r"30 mm at step 1 \(reach 9.0\d mm\)"):
        coarse = _run(robot, RR(), [[0.0, 0.0, 0.001], [0.0, 0.0, 0.031]])
    np.testing.assert_allclose(coarse.target_distance, [0.001, 0.03], atol=1e-12)
    lengths = [paper_robot().solve(q).length for q in (coarse.q0, coarse.q[0])]
    np.testing.assert_allclose(coarse.step_reach, 0.05 * np.array(lengths), rtol=1e-12)
