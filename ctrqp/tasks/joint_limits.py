"""Joint limits: the adaptive weight W(q) of Section IV-A and a hard-limit form for the QP."""

from __future__ import annotations

import dataclasses

import numpy as np

from ctrqp.description import JOINT_MARGIN, RobotDescription
from ctrqp.errors import ConfigurationError, TaskDefinitionError
from ctrqp.tasks.base import Inequality, Task, check_dt, check_gain, check_positive
from ctrqp.weights import joint_limit_weights

__all__ = ["JointLimits"]


class JointLimits(Task):
    """Keep the joints in the joint space: the exposed lengths ``gamma_i`` inside
    ``[gamma_min, gamma_max]``, the bases behind the constraint plane and (``ordering``) in
    order.

    Two complementary forms, both on by default:

    ``adaptive`` -- the weight ``W(q) = diag([1, w_1, ..., 1, w_n])`` of eq. primary_cost
        (:func:`ctrqp.weights.joint_limit_weights`), which penalises ``beta_i``-dot as
        ``gamma_i`` nears a limit. Used by every solver.
    ``hard`` -- the rows of the joint space over the step
        (:meth:`ctrqp.description.JointSpace.step_rows`): a step may close ``gain`` of the
        remaining distance to each limit less ``margin`` (a velocity damper), and never move a
        joint that is already closer than ``margin`` closer still. Honoured by the QP and by
        the limit-safe RR and TSGP.

    ``ordering`` (default: the robot's ``ordered_bases``) keeps the base order
    ``beta_i <= beta_{i+1}`` of Section IV-A ("extending the inner tube too much"), i.e. the
    upper limit ``gamma_i <= l_i - l_{i+1}`` (tighter than ``gamma_max`` for the paper robot's
    tube 2: 0.15 m); without it the rows are the gamma limits and ``beta_i <= 0``.

    ``margin`` (m) keeps a step from landing exactly on a limit, where the adaptive weight is
    infinite; it must be below half of every tube's range.
    """

    type_name = "joint_limits"
    file_inputs = ("robot",)

    def __init__(self, robot: RobotDescription, *, adaptive: bool = True, hard: bool = True,
                 margin: float = JOINT_MARGIN, gain: float = 1.0, ordering: bool | None = None,
                 name: str = "joint_limits") -> None:
        super().__init__(name=name)
        if not isinstance(robot, RobotDescription):
            raise TaskDefinitionError(f"JointLimits needs a ctrqp Robot, got {robot!r}")
        self.robot = robot
        self.adaptive = bool(adaptive)
        self.hard = bool(hard)
        self.ordering = robot.ordered_bases if ordering is None else bool(ordering)
        self.margin = check_positive(margin, "JointLimits margin", allow_zero=True)
        self.gain = check_gain(gain, "JointLimits gain")
        lo, hi = robot.gamma_limits
        if self.hard and np.any(2.0 * self.margin >= hi - lo):
            raise TaskDefinitionError(
                f"JointLimits margin {self.margin} m leaves no room inside the limits "
                f"[{lo.tolist()}, {hi.tolist()}] m")
        if not (self.adaptive or self.hard):
            raise TaskDefinitionError("JointLimits with adaptive=False and hard=False does "
                                      "nothing")
        space_of = (robot if self.ordering == robot.ordered_bases
                    else dataclasses.replace(robot, ordered_bases=self.ordering))
        self.space = space_of.joint_space

    def _check(self, kin) -> np.ndarray:
        q = np.asarray(kin.q, dtype=np.float64)
        if q.shape != (self.robot.dof,):
            raise ConfigurationError(
                f"task {self.name!r} is for a {self.robot.dof}-joint robot, the kinematics "
                f"have {q.shape[0]} joints")
        return q

    def weight(self, kin) -> np.ndarray | None:
        if not self.adaptive:
            return None
        return np.diag(joint_limit_weights(self.robot, self._check(kin)))

    def inequality(self, kin, dt) -> Inequality | None:
        if not self.hard:
            return None
        G, h = self.space.step_rows(self._check(kin), check_dt(dt), self.margin)
        return Inequality(G=G, h=self.gain * h, names=self.row_names(*self.space.names))
