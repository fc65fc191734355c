"""Manipulability objectives: gradients of the paper's performance indices (Section IV-B).

Each returns ``Objective(grad mu, gain)`` for the null space of eq. GPM_equation. A positive
gain increases the index, a negative one decreases it (use a negative gain to minimise the
oriented compliance, scenario 3). ``adaptive`` switches to the rule of
:class:`ctrqp.tasks.AdaptiveGain`, with ``|gain|`` as the cap.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ctrqp import manipulability as mi
from ctrqp.errors import ConfigurationError, TaskDefinitionError
from ctrqp.tasks.base import AdaptiveGain, Objective, Task, check_vector
from ctrqp.tasks.obstacle import ObstacleAvoidance
from ctrqp.weights import joint_limit_weights, joint_limit_weights_derivative

__all__ = ["Manipulability", "adaptive_gain"]

KINDS = ("vmi", "oriented_vmi", "body_vmi", "cmi", "compliance")
_JACOBIANS = ("position", "spatial")


def adaptive_gain(value) -> AdaptiveGain | None:
    """The ``adaptive`` option of a gradient task as an :class:`AdaptiveGain` (``None``:
    a fixed gain; ``True``: the default rule; a number: its ratio)."""
    if value is None or value is False:
        return None
    if value is True:
        return AdaptiveGain()
    if isinstance(value, AdaptiveGain):
        return value
    if isinstance(value, (int, float, np.floating)) and not isinstance(value, bool):
        return AdaptiveGain(ratio=float(value))
    raise TaskDefinitionError(
        f"adaptive must be None, a bool, a ratio or an AdaptiveGain, got {value!r}")


class Manipulability(Task):
    """A manipulability index as a null-space objective.

    ``kind``:

    ``"vmi"``
        tip VMI ``sqrt(det(J J^T))`` (eq. velo_manipul_def) of the tip position Jacobian
        ``Jp`` (``jacobian="position"``, default) or of the 6 x 2n spatial Jacobian
        (``"spatial"``). ``weighted=True`` uses ``J_w = J W^-1/2`` with the adaptive
        joint-limit weight (scenario 1); the gradient then includes ``dW/dq`` (the exact
        gradient; ``weight_derivative=False`` holds ``W`` fixed as the paper writes it).
    ``"oriented_vmi"``
        tip oriented VMI along ``direction`` (eq. oriented_VMI; 3 entries for ``Jp``, 6 for
        the spatial Jacobian).
    ``"body_vmi"``
        weighted whole-body VMI (eq. body_manipul) with position Jacobians ``J_v``. With
        ``obstacle`` (an :class:`ObstacleAvoidance`): at its closest backbone point along its
        ``rho``, only while the obstacle is active unless ``active_only=False``; since ``rho``
        turns with the configuration, the gradient includes ``d rho / dq``
        (:meth:`ctrqp.scene.Contact.rho_derivative`), the exact gradient of the index
        recorded as ``oriented_vmi`` (``direction_derivative=False`` holds ``rho`` fixed as
        eq. grad_mu writes it: near an obstacle the turn of ``rho`` dominates, and that
        gradient can point against the index's). Otherwise at
        fixed arc lengths ``points`` with ``directions`` (one unit vector each) and weights
        ``weights`` (``c_j``, default 1).
    ``"cmi"``
        CMI ``sqrt(det(C C^T))`` of the force-to-position compliance ``Cp[:, :3]``
        (``jacobian="position"``) or the full 6 x 6 ``C`` (``"spatial"``).
    ``"compliance"``
        oriented compliance ``[nu^T (C C^T)^-1 nu]^-1/2`` (eq. compliance_definition) of
        ``Cp[:, :3]`` along ``direction`` (3,), by default the direction of the shape's tip
        force. Minimise it with a negative gain.
    """

    type_name = "manipulability"

    needs_hessians = True

    def __init__(self, kind: Literal["vmi", "oriented_vmi", "body_vmi", "cmi", "compliance"]
                 = "vmi", *, gain: float = 1.0,
                 adaptive: bool | float | AdaptiveGain | None = None,
                 weighted: bool = False, weight_derivative: bool = True,
                 jacobian: Literal["position", "spatial"] = "position",
                 direction: ArrayLike | None = None,
                 obstacle: ObstacleAvoidance | None = None, active_only: bool = True,
                 direction_derivative: bool = True,
                 points: ArrayLike | None = None, directions: ArrayLike | None = None,
                 weights: ArrayLike | None = None, name: str | None = None) -> None:
        if kind not in KINDS:
            raise TaskDefinitionError(f"Manipulability kind must be one of {KINDS}, got "
                                      f"{kind!r}")
        super().__init__(name=kind if name is None else name)
        self.kind = kind
        self.needs_compliance_hessians = kind in ("cmi", "compliance")
        try:
            self.gain = float(gain)
        except (TypeError, ValueError):
            raise TaskDefinitionError(f"gain must be a number, got {gain!r}") from None
        if not math.isfinite(self.gain):
            raise TaskDefinitionError(f"gain must be finite, got {gain!r}")
        self.adaptive = adaptive_gain(adaptive)
        if jacobian not in _JACOBIANS:
            raise TaskDefinitionError(f"jacobian must be one of {_JACOBIANS}, got {jacobian!r}")
        self.jacobian = jacobian
        self.weighted = bool(weighted)
        self.weight_derivative = bool(weight_derivative)
        if self.weighted and kind != "vmi":
            raise TaskDefinitionError("weighted=True applies to kind='vmi' only")
        self.direction: np.ndarray | None = None
        if kind == "oriented_vmi":
            if direction is None:
                raise TaskDefinitionError("kind='oriented_vmi' needs a direction")
            size = 3 if jacobian == "position" else 6
            self.direction = check_vector(direction, "direction", size, unit=True)
        elif kind == "compliance":
            if jacobian != "position":
                raise TaskDefinitionError("kind='compliance' uses Cp[:, :3] (jacobian='position')")
            if direction is not None:
                self.direction = check_vector(direction, "direction", 3, unit=True)
        elif direction is not None:
            raise TaskDefinitionError(f"kind={kind!r} takes no direction")
        self.obstacle = obstacle
        self.active_only = bool(active_only)
        self.direction_derivative = bool(direction_derivative)
        self.body_points: np.ndarray | None = None
        self.body_directions: np.ndarray | None = None
        self.body_weights: np.ndarray | None = None
        if kind == "body_vmi":
            self._init_body(obstacle, points, directions, weights)
        elif obstacle is not None or points is not None or directions is not None \
                or weights is not None:
            raise TaskDefinitionError("obstacle / points / directions / weights apply to "
                                      "kind='body_vmi' only")

    def _init_body(self, obstacle, points, directions, weights) -> None:
        if obstacle is not None:
            if not isinstance(obstacle, ObstacleAvoidance):
                raise TaskDefinitionError(
                    f"obstacle must be an ObstacleAvoidance task, got {obstacle!r}")
            if points is not None or directions is not None or weights is not None:
                raise TaskDefinitionError("give either obstacle or points/directions")
            return
        if points is None or directions is None:
            raise TaskDefinitionError("kind='body_vmi' needs obstacle=... or points= and "
                                      "directions=")
        pts = np.atleast_1d(np.array(points, dtype=np.float64))
        if pts.ndim != 1 or pts.size == 0 or not np.all(np.isfinite(pts)) or np.any(pts <= 0):
            raise TaskDefinitionError(f"points must be arc lengths > 0, got {points!r}")
        dirs = np.array(directions, dtype=np.float64).reshape(-1, 3) if np.size(
            directions) else np.zeros((0, 3))
        if dirs.shape[0] != pts.size:
            raise TaskDefinitionError(
                f"directions needs one 3-vector per point ({pts.size}), got {np.shape(directions)}")
        dirs = np.array([check_vector(d, f"directions[{j}]", 3, unit=True)
                         for j, d in enumerate(dirs)])
        c = np.ones(pts.size) if weights is None else np.array(weights, dtype=np.float64)
        if c.shape != pts.shape or not np.all(np.isfinite(c)) or np.any(c < 0):
            raise TaskDefinitionError(f"weights needs one c_j >= 0 per point, got {weights!r}")
        self.body_points, self.body_directions, self.body_weights = pts, dirs, c

    @property
    def recorded_index(self) -> str | None:
        """``vmi`` / ``vmi_weighted`` for the tip VMI of ``Jp``, ``oriented_vmi`` for the body
        VMI at an obstacle's closest point, ``oriented_cmi`` for the compliance along the tip
        force; ``None`` for the kinds no recorded index measures as this task does."""
        if self.kind == "vmi" and self.jacobian == "position":
            return "vmi_weighted" if self.weighted else "vmi"
        if self.kind == "body_vmi" and self.obstacle is not None:
            return "oriented_vmi"
        if self.kind == "compliance" and self.direction is None:
            return "oriented_cmi"
        return None

    # ------------------------------------------------------------------ protocol
    def points(self, shape) -> list[float]:
        if self.kind != "body_vmi":
            return []
        if self.obstacle is not None:
            contact = self.obstacle.closest(shape)
            if self.active_only and not contact.active:
                return []
            return [contact.s]
        return [] if self.body_points is None else self.body_points.tolist()

    def index(self, kin) -> mi.IndexValue | None:
        """The index and its gradient at ``kin`` (``None`` when it does not apply now, e.g. a
        body VMI whose obstacle is inactive)."""
        if kin.dJ is None or (self.needs_compliance_hessians and kin.dC is None):
            raise ConfigurationError(
                f"task {self.name!r} needs the Hessians"
                f"{' of C' if self.needs_compliance_hessians else ''}: compute the kinematics "
                "with hessians=True (ctrqp.tasks.stack_kinematics does)")
        position = self.jacobian == "position"
        if self.kind == "vmi":
            J, dJ = (kin.Jp, kin.dJp) if position else (kin.J, kin.dJ)
            if not self.weighted:
                return mi.vmi(J, dJ)
            w = joint_limit_weights(kin.robot, kin.q)
            dw = (joint_limit_weights_derivative(kin.robot, kin.q) if self.weight_derivative
                  else None)
            return mi.vmi(J, dJ, w=w, dw=dw)
        if self.kind == "oriented_vmi":
            J, dJ = (kin.Jp, kin.dJp) if position else (kin.J, kin.dJ)
            assert self.direction is not None  # required for this kind in __init__
            return mi.oriented_vmi(J, self.direction, dJ)
        if self.kind == "cmi":
            if position:
                return mi.cmi(kin.Cp[:, :3], kin.dCp[:, :3, :])
            return mi.cmi(kin.C, kin.dC)
        if self.kind == "compliance":
            nu = self.direction
            if nu is None:
                force = np.asarray(kin.shape.wrench[:3], dtype=np.float64)
                norm = float(np.linalg.norm(force))
                if not norm > 0.0:
                    raise TaskDefinitionError(
                        f"task {self.name!r} has no direction and the tip force is zero")
                nu = force / norm
            return mi.oriented_cmi(kin.Cp[:, :3], nu, kin.dCp[:, :3, :])
        # body_vmi
        if self.obstacle is not None:
            contact = self.obstacle.closest(kin.shape)
            if (self.active_only and not contact.active) or not np.linalg.norm(contact.rho):
                return None
            point = self.body_point(kin, contact.s)
            drho = (contact.rho_derivative(point.Jp, point.J[3:]) if self.direction_derivative
                    else None)
            return mi.oriented_vmi(point.Jp, contact.rho, point.dJp, drho=drho)
        assert self.body_points is not None and self.body_directions is not None \
            and self.body_weights is not None
        bps = [self.body_point(kin, s) for s in self.body_points]
        dJs = [b.dJp for b in bps if b.dJp is not None]
        return mi.body_vmi([b.Jp for b in bps], self.body_directions, self.body_weights,
                           dJs if len(dJs) == len(bps) else None)

    def objective(self, kin) -> Objective | None:
        idx = self.index(kin)
        if idx is None:
            return None
        if idx.gradient is None:
            raise ConfigurationError(f"task {self.name!r}: the kinematics carry no Hessians")
        return Objective(idx.gradient, self.gain, adaptive=self.adaptive, value=idx.value,
                         name=self.name)
