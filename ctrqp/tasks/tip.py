"""Tip tracking: position (and optionally orientation) rows of eq. primary_constr."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from ctrqp.errors import TaskDefinitionError
from ctrqp.tasks.base import Equality, Task, check_dt, check_gain, check_vector

__all__ = ["TipPosition"]

_KEEP = object()


class TipPosition(Task):
    """Move the tip toward ``target`` in one step of ``dt`` (the paper's tracking form).

    Rows ``Jp q-dot = gain (target - p) / dt`` with ``p`` the tip position and ``Jp = dp/dq``
    (3 x 2n). With ``orientation`` (a 3 x 3 rotation), three more rows
    ``J_omega q-dot = orientation_gain log(R_d R^T)^vee / dt`` with ``J_omega`` the angular
    rows of the spatial Jacobian (``omega`` is the spatial angular velocity,
    ``R-dot = omega^ R``).

    ``gain`` in (0, 1]: 1 reaches the target in one step to first order (dead-beat), smaller
    values approach it geometrically. ``target`` may be ``None`` and set later with
    :meth:`set_target` (the simulation updates it every step).
    """

    type_name = "tip_position"
    file_inputs = ("target",)
    tracks_trajectory = True

    def __init__(self, target: ArrayLike | None = None, *, gain: float = 1.0,
                 orientation: ArrayLike | None = None,
                 orientation_gain: float | None = None, soft: bool = False, cost: float = 1.0,
                 priority: int = 0, name: str = "tip") -> None:
        super().__init__(name=name, soft=soft, cost=cost, priority=priority)
        self.gain = check_gain(gain, "TipPosition gain")
        self.orientation_gain = (self.gain if orientation_gain is None else
                                 check_gain(orientation_gain, "TipPosition orientation_gain"))
        self.target: np.ndarray | None = None
        self.orientation: np.ndarray | None = None
        self.set_target(target, orientation)

    def set_target(self, target, orientation=_KEEP) -> None:
        """Replace the target position (3,) and, if given, the orientation (3 x 3; ``None``
        drops the orientation rows, leaving it out keeps the current one)."""
        self.target = None if target is None else check_vector(target, "target", 3)
        if orientation is _KEEP:
            return
        if orientation is None:
            self.orientation = None
            return
        R = np.array(orientation, dtype=np.float64)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise TaskDefinitionError(f"orientation must be a finite 3 x 3 rotation, got {R}")
        if not (np.allclose(R.T @ R, np.eye(3), atol=1e-8) and np.linalg.det(R) > 0.0):
            raise TaskDefinitionError("orientation must be a rotation matrix (R^T R = I, "
                                      "det R = +1)")
        self.orientation = R

    def error(self, kin) -> np.ndarray:
        """``target - p`` (m), with the orientation error ``log(R_d R^T)^vee`` (rad) appended
        when an orientation is set."""
        if self.target is None:
            raise TaskDefinitionError(f"task {self.name!r} has no target: call set_target()")
        shape = kin.shape
        err = self.target - shape.positions[-1]
        if self.orientation is None:
            return err
        rotvec = Rotation.from_matrix(self.orientation @ shape.rotations[-1].T).as_rotvec()
        return np.concatenate([err, rotvec])

    def equality(self, kin, dt) -> Equality:
        dt = check_dt(dt)
        err = self.error(kin)
        b = self.gain * err[:3] / dt
        if self.orientation is None:
            return Equality(kin.Jp, b, self.row_names("x", "y", "z"), dA=kin.dJp)
        A = np.vstack([kin.Jp, kin.J[3:]])
        b = np.concatenate([b, self.orientation_gain * err[3:] / dt])
        dA = None if kin.dJ is None else np.concatenate([kin.dJp, kin.dJ[3:]])
        return Equality(A, b, self.row_names("x", "y", "z", "wx", "wy", "wz"), dA=dA)
