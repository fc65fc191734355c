"""Soft rows, priority levels and the diagnostics of the QP layer."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import qpsolvers

from ctrqp.configuration import Configuration
from ctrqp.errors import NoSolutionFound, TaskDefinitionError
from ctrqp.scenario import parse_scenario
from ctrqp.solvers import DLS, QP, RR, TSGP
from ctrqp.tasks import Equality, Inequality, JointLimits, Task, TipPosition

BACKENDS = list(qpsolvers.available_solvers)


class Rows(Task):
    def __init__(self, A, b, *, name, **kw):
        super().__init__(name=name, **kw)
        self.A, self.b = np.atleast_2d(A), np.atleast_1d(b)

    def equality(self, kin, dt):
        return Equality(self.A, self.b)


class Box(Task):
    def __init__(self, limit, *, name="box"):
        super().__init__(name=name)
        self.limit = limit

    def inequality(self, kin, dt):
        return Inequality(lb=np.full(6, -self.limit), ub=np.full(6, self.limit))


def kin():
    return SimpleNamespace(q=np.zeros(6))


@pytest.mark.parametrize("backend", BACKENDS)
def test_conflicting_soft_tasks_meet_at_the_cost_weighted_mean(backend):
    rng = np.random.default_rng(0)
    J = rng.normal(size=(3, 6))
    v1, v2 = rng.normal(size=3), rng.normal(size=3)
    stack = [Rows(J, v1, name="a", soft=True, cost=1.0),
             Rows(J, v2, name="b", soft=True, cost=3.0)]
    out = QP(backend).solve(kin(), stack, 0.5)
    np.testing.assert_allclose(J @ out.qdot, (v1 + 3.0 * v2) / 4.0, rtol=1e-6, atol=1e-7)


def test_soft_tip_tasks_on_the_robot(robot, smooth_configs):
    cfg = Configuration(robot, robot.q_from(*smooth_configs[0]))
    a, b = cfg.tip + np.array([0.002, 0, 0]), cfg.tip + np.array([0, 0.002, 0])
    stack = [TipPosition(a, soft=True, cost=1.0, name="a"),
             TipPosition(b, soft=True, cost=3.0, name="b"), JointLimits(robot)]
    out = QP().solve(cfg, stack, 0.5)
    kinematics = cfg.kinematics()
    np.testing.assert_allclose(kinematics.Jp @ out.qdot * 0.5, (a + 3 * b) / 4 - cfg.tip,
                               rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
def test_priorities_are_lexicographic(backend):
    """Two conflicting hard tasks at levels 0 and 1: level 0 holds to 1e-9, level 1 is the
    least-squares solution in level 0's null space (the classical projection)."""
    rng = np.random.default_rng(1)
    A0, b0 = rng.normal(size=(3, 6)), rng.normal(size=3)
    A1, b1 = rng.normal(size=(4, 6)), rng.normal(size=4)
    stack = [Rows(A0, b0, name="first"), Rows(A1, b1, name="second", priority=1)]
    out = QP(backend).solve(kin(), stack, 0.5)
    np.testing.assert_allclose(A0 @ out.qdot, b0, atol=1e-9)
    p0 = np.linalg.pinv(A0)
    x0 = p0 @ b0
    N0 = np.eye(6) - p0 @ A0
    expected = x0 + np.linalg.pinv(A1 @ N0) @ (b1 - A1 @ x0)
    np.testing.assert_allclose(out.qdot, expected, rtol=1e-6, atol=1e-7)


def test_a_level_left_without_freedom_has_no_effect():
    rng = np.random.default_rng(2)
    A0, b0 = rng.normal(size=(6, 6)), rng.normal(size=6)
    stack = [Rows(A0, b0, name="all"), Rows(np.eye(6)[:2], [5.0, 5.0], name="late",
                                            priority=1)]
    out = QP().solve(kin(), stack, 0.5)
    np.testing.assert_allclose(out.qdot, np.linalg.solve(A0, b0), atol=1e-9)


def test_priorities_respect_the_bounds():
    """Level 1 asks for more than the box allows: it gets the best it can inside."""
    stack = [Rows(np.eye(6)[:1], [0.1], name="first"),
             Rows(np.eye(6)[1:2], [2.0], name="second", priority=1), Box(0.5)]
    out = QP().solve(kin(), stack, 0.5)
    np.testing.assert_allclose(out.qdot[:2], [0.1, 0.5], atol=1e-8)


def test_one_level_of_hard_rows_is_the_plain_qp():
    rng = np.random.default_rng(3)
    A, b = rng.normal(size=(3, 6)), rng.normal(size=3)
    plain = QP().solve(kin(), [Rows(A, b, name="r")], 0.5)
    leveled = QP().solve(kin(), [Rows(A, b, name="r", priority=2)], 0.5)
    np.testing.assert_array_equal(plain.qdot, leveled.qdot)
    assert plain.problem.plain and leveled.problem.plain


def test_closed_forms_refuse_soft_rows_and_levels_and_name_the_qp():
    soft = [Rows(np.eye(6)[:2], [1.0, 1.0], name="s", soft=True)]
    levels = [Rows(np.eye(6)[:1], [1.0], name="a"), Rows(np.eye(6)[1:2], [1.0], name="b",
                                                         priority=1)]
    for solver in (RR(), TSGP()):
        for stack in (soft, levels):
            with pytest.raises(TaskDefinitionError, match="use the QP solver"):
                solver.solve(kin(), stack, 0.5)
    with pytest.raises(TaskDefinitionError, match="priority levels"):
        DLS().solve(kin(), levels, 0.5)
    out = DLS(damping=1e-9, joint_weight=1e-9).solve(kin(), soft, 0.5)  # weighs them
    np.testing.assert_allclose(out.qdot[:2], [1.0, 1.0], rtol=1e-6)


def test_task_options_are_validated():
    for bad in ({"cost": 0.0}, {"cost": -1.0}, {"priority": -1}, {"priority": 1.5},
                {"soft": "yes"}):
        with pytest.raises(TaskDefinitionError):
            TipPosition([0, 0, 0.1], **bad)


def test_soft_and_priority_from_a_task_file():
    data = {"robot": {"preset": "paper"},
            "start": {"alpha": [0.0, 2.0, -1.0], "gamma": [0.063, 0.047, 0.041]},
            "trajectory": {"type": "line", "origin": "tip", "end": [0.002, 0, 0], "points": 2},
            "tasks": [{"type": "tip_position", "soft": True, "cost": 3.0},
                      {"type": "joint_limits"},
                      {"type": "body_velocity", "s": 0.05, "velocity": [0, 0, 0],
                       "priority": 1}],
            "controllers": [{"type": "qp"}]}
    scn = parse_scenario(data, source="soft.toml")
    tip, _, body = scn.build_stack("qp")
    assert tip.soft and tip.cost == 3.0 and body.priority == 1
    assert scn.run("qp").completed


@pytest.mark.parametrize("backend", BACKENDS)
def test_fallback_order(backend):
    rng = np.random.default_rng(4)
    A, b = rng.normal(size=(3, 6)), rng.normal(size=3)
    stack = [Rows(A, b, name="r"), Box(10.0)]
    solo = QP(backend).solve(kin(), stack, 0.5)
    both = QP([backend, "daqp" if backend != "daqp" else "quadprog"]).solve(kin(), stack, 0.5)
    np.testing.assert_allclose(both.qdot, solo.qdot, atol=1e-12)
    assert both.info["backend"] == backend and "+" in both.solver


def test_infeasible_levels_name_the_conflict():
    stack = [Rows(np.eye(6)[:1], [1.0], name="first"), Box(0.5)]
    with pytest.raises(NoSolutionFound, match=r"first:row0.*box:alpha_1_max"):
        QP().solve(kin(), stack, 0.5)
