"""Velocity of a body point at a given arc length (a row block of eq. primary_constr)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ctrqp.errors import TaskDefinitionError
from ctrqp.tasks.base import Equality, Task, check_positive, check_vector

__all__ = ["BodyVelocity"]


class BodyVelocity(Task):
    """Prescribe the velocity of the backbone point at arc length ``s`` (m from the base plane).

    ``velocity`` (3,) gives the rows ``Jp(s) q-dot = v`` (``Jp(s) = dp(s)/dq``); ``angular``
    (3,), optional, adds ``J_omega(s) q-dot = omega`` (spatial angular velocity). Stacked with
    the tip task this is the augmented Jacobian of eq. primary_constr. ``s`` must lie on the
    backbone of every shape the task is used with (``0 < s <= s_e,1``).
    """

    type_name = "body_velocity"

    def __init__(self, s: float, velocity: ArrayLike | None = None, *,
                 angular: ArrayLike | None = None, soft: bool = False,
                 cost: float = 1.0, priority: int = 0, name: str = "body") -> None:
        super().__init__(name=name, soft=soft, cost=cost, priority=priority)
        self.s = check_positive(s, "BodyVelocity arc length s")
        if velocity is None and angular is None:
            raise TaskDefinitionError("BodyVelocity needs a velocity, an angular velocity or "
                                      "both")
        self.velocity = None if velocity is None else check_vector(velocity, "velocity", 3)
        self.angular = None if angular is None else check_vector(angular, "angular", 3)

    def points(self, shape) -> list[float]:
        return [self.s]

    def equality(self, kin, dt) -> Equality:
        point = self.body_point(kin, self.s)
        rows, b, labels = [], [], []
        second: list[np.ndarray | None] = []
        if self.velocity is not None:
            rows.append(point.Jp)
            b.append(self.velocity)
            labels += ["x", "y", "z"]
            second.append(point.dJp)
        if self.angular is not None:
            rows.append(point.J[3:])
            b.append(self.angular)
            labels += ["wx", "wy", "wz"]
            second.append(None if point.dJ is None else point.dJ[3:])
        present = [h for h in second if h is not None]
        dA = np.concatenate(present) if len(present) == len(second) else None
        return Equality(np.vstack(rows), np.concatenate(b), self.row_names(*labels), dA=dA)
