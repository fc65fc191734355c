"""Task objects for redundancy resolution (paper Section IV), in the style of pink / mink.

A stack is a list of :class:`Task` objects (see :mod:`ctrqp.tasks.base` for the contract
and what ``gain`` means); a solver of :mod:`ctrqp.solvers` turns ``(configuration, stack,
dt)`` into ``q-dot``, computing exactly the kinematics the stack needs
(:func:`stack_kinematics`).

Example::

    robot = ctrqp.paper_robot()
    cfg = Configuration(robot, q)
    stack = [TipPosition(target), JointLimits(robot), Manipulability("vmi", gain=0.5)]
    qdot = TSGP().solve(cfg, stack, dt=0.5)     # or QP("daqp"), RR(), DLS()
"""

from __future__ import annotations

from collections.abc import Sequence

from ctrqp.configuration import Configuration
from ctrqp.derivatives import JACOBIAN_ONLY, Hessians, Kinematics
from ctrqp.tasks.base import (
    POINT_TOLERANCE,
    AdaptiveGain,
    BodyPoint,
    Equality,
    Inequality,
    Objective,
    Task,
    check_stack,
    task_types,
)
from ctrqp.tasks.body import BodyVelocity
from ctrqp.tasks.joint_limits import JointLimits
from ctrqp.tasks.manipulability import Manipulability
from ctrqp.tasks.obstacle import Contact, ObstacleAvoidance
from ctrqp.tasks.stability import ElasticStability
from ctrqp.tasks.tip import TipPosition
from ctrqp.tasks.velocity_limits import VelocityLimits, velocity_bounds

__all__ = [
    "POINT_TOLERANCE",
    "AdaptiveGain",
    "BodyPoint",
    "BodyVelocity",
    "Contact",
    "ElasticStability",
    "Equality",
    "Inequality",
    "JointLimits",
    "Manipulability",
    "Objective",
    "ObstacleAvoidance",
    "Task",
    "TipPosition",
    "VelocityLimits",
    "check_stack",
    "hessians_needed",
    "merge_points",
    "needs_hessians",
    "optimised_index",
    "prepare",
    "stack_kinematics",
    "stack_points",
    "task_types",
    "velocity_bounds",
]


def optimised_index(stack: Sequence[Task]) -> str | None:
    """The recorded index (:mod:`ctrqp.indices`) that the stack climbs: the
    :attr:`~ctrqp.tasks.Task.recorded_index` of its first task that has one, else ``None``."""
    return next((task.recorded_index for task in check_stack(stack)
                 if task.recorded_index is not None), None)


def needs_hessians(stack: Sequence[Task]) -> bool:
    """Whether any task of the stack needs the q-derivatives of the Jacobians."""
    return any(task.needs_hessians for task in check_stack(stack))


def hessians_needed(stack: Sequence[Task]) -> Hessians:
    """The ``hessians`` argument the stack's kinematics need: ``False``, ``"J"``
    (:data:`~ctrqp.derivatives.JACOBIAN_ONLY`: no task uses the compliance's derivatives) or
    ``True``."""
    if not needs_hessians(stack):
        return False
    return True if any(task.needs_compliance_hessians for task in stack) else JACOBIAN_ONLY


def stack_points(shape, stack: Sequence[Task]) -> list[float]:
    """Sorted union of the body points every task of ``stack`` asks for at ``shape``
    (arc lengths within :data:`POINT_TOLERANCE` merged)."""
    return merge_points(s for task in check_stack(stack) for s in task.points(shape))


def merge_points(points) -> list[float]:
    """Sorted arc lengths with those within :data:`POINT_TOLERANCE` merged."""
    merged: list[float] = []
    for s in sorted(float(x) for x in points):
        if not merged or s - merged[-1] > POINT_TOLERANCE:
            merged.append(s)
    return merged


def stack_kinematics(cfg: Configuration, stack: Sequence[Task],
                     extra_points: Sequence[float] = ()) -> Kinematics:
    """The kinematics ``stack`` needs at ``cfg`` -- every task's body points (and
    ``extra_points``), and the Hessians if a task needs them -- from the configuration's
    cache when it has them."""
    points = merge_points([*stack_points(cfg.shape, stack), *extra_points])
    stability = any(task.needs_stability for task in stack)
    return cfg.kinematics(hessians=hessians_needed(stack), points=points, stability=stability)


def prepare(robot, q, stack: Sequence[Task], wrench=None, guess=None) -> Kinematics:
    """The kinematics ``stack`` needs at ``q`` (alias of the 0.1 API, kept for scripts:
    ``stack_kinematics(Configuration(robot, q, wrench, guess=guess), stack)``)."""
    return stack_kinematics(Configuration(robot, q, wrench, guess=guess), stack)
