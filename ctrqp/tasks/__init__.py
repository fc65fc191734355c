"""Task objects for redundancy resolution (paper Section IV), in the style of pink / mink.

A stack is a list of tasks; :func:`prepare` solves the shape and computes the kinematics the
stack needs, and a solver of :mod:`ctrqp.solvers` turns ``(kin, stack, dt)`` into ``q-dot``.
See :mod:`ctrqp.tasks.base` for the protocol.

Example::

    robot = ctrqp.paper_robot()
    stack = [TipPosition(target), JointLimits(robot), Manipulability("vmi", gain=0.5)]
    kin = prepare(robot, q, stack)              # shape, J, Hessians, body points
    qdot = TSGP().solve(kin, stack, dt=0.5)     # or QP("daqp"), RR(), DLS()
"""

from __future__ import annotations

from collections.abc import Sequence

from ctrqp.tasks.base import (
    POINT_TOLERANCE,
    AdaptiveGain,
    BodyPoint,
    Equality,
    Inequality,
    Objective,
    Task,
)
from ctrqp.tasks.body import BodyVelocity
from ctrqp.tasks.joint_limits import JointLimits
from ctrqp.tasks.manipulability import Manipulability
from ctrqp.tasks.obstacle import Contact, ObstacleAvoidance
from ctrqp.tasks.tip import TipPosition
from ctrqp.tasks.velocity_limits import VelocityLimits

__all__ = [
    "AdaptiveGain",
    "BodyPoint",
    "BodyVelocity",
    "Contact",
    "Equality",
    "Inequality",
    "JointLimits",
    "Manipulability",
    "Objective",
    "ObstacleAvoidance",
    "Task",
    "TipPosition",
    "VelocityLimits",
    "needs_hessians",
    "prepare",
    "stack_points",
]


def needs_hessians(stack: Sequence) -> bool:
    """Whether any task of the stack needs the q-derivatives of the Jacobians."""
    return any(bool(getattr(task, "needs_hessians", False)) for task in stack)


def stack_points(shape, stack: Sequence) -> list[float]:
    """Sorted union of the body points every task of ``stack`` asks for at ``shape``
    (arc lengths within :data:`POINT_TOLERANCE` merged)."""
    pts: list[float] = []
    for task in stack:
        fn = getattr(task, "points", None)
        if fn is not None:
            pts.extend(float(s) for s in fn(shape))
    merged: list[float] = []
    for s in sorted(pts):
        if not merged or s - merged[-1] > POINT_TOLERANCE:
            merged.append(s)
    return merged


def prepare(robot, q, stack: Sequence, wrench=None, guess=None):
    """Solve the shape at ``q`` (under the tip ``wrench``, warm-started from ``guess``) and
    compute the kinematics ``stack`` needs: every task's body points, and the Hessians if any
    task needs them. Returns a :class:`ctrqp.derivatives.Kinematics`."""
    from ctrqp.derivatives import kinematics_at

    shape = robot.solve(q, wrench, guess=guess)
    return kinematics_at(shape, hessians=needs_hessians(stack),
                         points=stack_points(shape, stack))
