"""Joint velocity limits as QP bounds."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ctrqp.errors import ConfigurationError, TaskDefinitionError
from ctrqp.tasks.base import Inequality, Task, check_positive

__all__ = ["VelocityLimits", "velocity_bounds"]


class VelocityLimits(Task):
    """Bounds ``|alpha-dot_i| <= rotation`` (rad/s) and ``|beta-dot_i| <= translation`` (m/s).

    Either give ``rotation`` and/or ``translation`` (``None`` leaves that kind free), or
    ``limits``, one positive entry per joint in ``q`` order (``inf`` for a free joint).
    The QP and the limit-safe RR and TSGP honour them (bounds); DLS and the paper's closed
    forms (``limits=False``) do not, and a run that exceeds them warns
    (:class:`~ctrqp.errors.JointSpeedWarning`).
    """

    type_name = "velocity_limits"

    def __init__(self, *, rotation: float | None = None, translation: float | None = None,
                 limits: ArrayLike | None = None, name: str = "velocity_limits") -> None:
        super().__init__(name=name)
        if limits is not None:
            if rotation is not None or translation is not None:
                raise TaskDefinitionError("give either limits or rotation/translation, not both")
            try:
                arr = np.array(limits, dtype=np.float64)
            except (TypeError, ValueError):
                raise TaskDefinitionError(f"limits must be numbers, got {limits!r}") from None
            if arr.ndim != 1 or arr.size == 0 or arr.size % 2:
                raise TaskDefinitionError(
                    f"limits needs one entry per joint (2n), got shape {arr.shape}")
            if np.any(np.isnan(arr)) or np.any(arr <= 0.0):
                raise TaskDefinitionError(f"limits must be > 0 (inf for free), got {arr}")
            self.limits: np.ndarray | None = arr
            self.rotation = self.translation = None
        else:
            if rotation is None and translation is None:
                raise TaskDefinitionError("VelocityLimits needs rotation, translation or limits")
            self.limits = None
            self.rotation = (None if rotation is None else
                             check_positive(rotation, "rotation limit", allow_inf=True))
            self.translation = (None if translation is None else
                                check_positive(translation, "translation limit",
                                               allow_inf=True))

    def bounds(self, dof: int) -> np.ndarray:
        """The limit per joint (2n,)."""
        if self.limits is not None:
            if self.limits.size != dof:
                raise ConfigurationError(
                    f"task {self.name!r} has {self.limits.size} limits for {dof} joints")
            return self.limits.copy()
        v = np.full(dof, np.inf)
        if self.rotation is not None:
            v[0::2] = self.rotation
        if self.translation is not None:
            v[1::2] = self.translation
        return v

    def inequality(self, kin, dt) -> Inequality:
        v = self.bounds(len(kin.q))
        return Inequality(lb=-v, ub=v)


def velocity_bounds(stack, dof: int) -> np.ndarray:
    """The tightest joint velocity limit per joint over the stack's :class:`VelocityLimits`
    tasks (2n,; ``inf`` where none applies)."""
    out = np.full(dof, np.inf)
    for task in stack:
        if isinstance(task, VelocityLimits):
            out = np.minimum(out, task.bounds(dof))
    return out
