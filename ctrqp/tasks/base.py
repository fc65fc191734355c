"""Task protocol: the small typed results tasks return, the base class and its helpers.

A task is an object with a ``name`` and any of the following (every method is optional; the
base class returns ``None`` / ``[]`` for the ones a task does not override):

``points(shape) -> list[float]``
    Arc lengths of the body points whose Jacobians the task needs. The caller computes the
    kinematics with the union of every task's points (:func:`ctrqp.tasks.prepare`).
``needs_hessians``
    ``True`` when the task needs ``dJ/dq`` (manipulability gradients).
``equality(kin, dt) -> Equality | None``
    Rows ``A q-dot = b`` (eq. primary_constr).
``weight(kin) -> np.ndarray | None``
    A symmetric positive-definite ``2n x 2n`` weight ``W(q)`` (eq. primary_cost). Several
    weights in one stack are summed (their costs add).
``objective(kin) -> Objective | None``
    A performance-index gradient ``grad mu`` and a gain ``alpha`` (eq. GPM_equation).
``inequality(kin, dt) -> Inequality | None``
    Rows ``G q-dot <= h`` and bounds ``lb <= q-dot <= ub``; only the QP solver honours them
    exactly, the closed-form solvers report them as violated.

Tasks look up their body point's Jacobian in the kinematics by arc length with
:meth:`Task.body_point`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ctrqp.errors import ConfigurationError, TaskDefinitionError

if TYPE_CHECKING:
    from ctrqp.derivatives import Kinematics
    from ctrqp.mechanics.shape import Shape

__all__ = [
    "POINT_TOLERANCE",
    "AdaptiveGain",
    "BodyPoint",
    "Equality",
    "Inequality",
    "Objective",
    "Task",
]

#: Two arc lengths closer than this (m) name the same body point.
POINT_TOLERANCE = 1e-9


def _float_array(value, name: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TaskDefinitionError(f"{name} must be a real array: {exc}") from None
    if shape is not None and arr.shape != shape:
        raise TaskDefinitionError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


def _rows(kind: str, mname: str, matrix, vname: str, vector, names):
    """Validated ``(matrix (m x 2n), vector (m,), names)`` of a block of task rows."""
    M = np.atleast_2d(_float_array(matrix, f"{kind}.{mname}"))
    v = np.atleast_1d(_float_array(vector, f"{kind}.{vname}"))
    if M.ndim != 2 or v.shape != (M.shape[0],):
        raise TaskDefinitionError(
            f"{kind} needs {mname} (m x 2n) and {vname} (m,), got {M.shape} and {v.shape}")
    names = tuple(names) or tuple(f"row{i}" for i in range(M.shape[0]))
    if len(names) != M.shape[0]:
        raise TaskDefinitionError(f"{kind} has {M.shape[0]} rows but {len(names)} names")
    return M, v, names


@dataclass(frozen=True)
class Equality:
    """Rows ``A q-dot = b`` of a task; ``names`` labels each row (for reports)."""

    A: np.ndarray
    b: np.ndarray
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        A, b, names = _rows("Equality", "A", self.A, "b", self.b, self.names)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "names", names)


@dataclass(frozen=True)
class Inequality:
    """Rows ``G q-dot <= h`` (``names`` labels each row) and bounds ``lb <= q-dot <= ub``.

    Any part may be ``None``; use ``+/-inf`` in ``lb`` / ``ub`` for free joints.
    """

    G: np.ndarray | None = None
    h: np.ndarray | None = None
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if (self.G is None) != (self.h is None):
            raise TaskDefinitionError("Inequality needs both G and h, or neither")
        if self.G is not None:
            G, h, names = _rows("Inequality", "G", self.G, "h", self.h, self.names)
            object.__setattr__(self, "G", G)
            object.__setattr__(self, "h", h)
            object.__setattr__(self, "names", names)
        for key in ("lb", "ub"):
            value = getattr(self, key)
            if value is not None:
                arr = np.atleast_1d(_float_array(value, f"Inequality.{key}"))
                if arr.ndim != 1:
                    raise TaskDefinitionError(f"Inequality.{key} must be a vector")
                object.__setattr__(self, key, arr)
        if self.lb is not None and self.ub is not None and self.lb.shape != self.ub.shape:
            raise TaskDefinitionError(
                f"Inequality bounds differ in shape: {self.lb.shape} and {self.ub.shape}")


@dataclass(frozen=True)
class AdaptiveGain:
    """The adaptive-alpha rule (the paper's "alpha that balances the desired velocity and the
    null-space projection", Section IV-C).

    With ``qdot_p`` the primary motion (eq. primary_task) and ``qdot_n = N W^-1 grad mu`` the
    null-space motion per unit gain (``N = I - W^-1 J^T (J W^-1 J^T)^-1 J``), the gain is

        |alpha| = min(|gain|, ratio * max(||qdot_p||_W, min_primary) / ||qdot_n||_W)

    with the sign of the task's ``gain``, ``||x||_W = sqrt(x^T W x)``. The two motions are
    W-orthogonal (``qdot_p^T W qdot_n = 0`` because ``J N = 0``), so the null-space motion is
    exactly ``ratio`` times the primary motion in the cost's own norm, and the task's ``gain``
    caps ``|alpha|`` where the gradient is tiny. ``min_primary`` (same units as the W-norm of
    q-dot) keeps optimising while the primary motion is zero (e.g. holding a target); with the
    default 0 the robot stays put when there is nothing to track. Without equality rows the
    primary motion is zero.
    """

    ratio: float = 0.5
    min_primary: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.ratio) and self.ratio > 0.0):
            raise TaskDefinitionError(f"AdaptiveGain.ratio must be finite and > 0, got "
                                      f"{self.ratio!r}")
        if not (math.isfinite(self.min_primary) and self.min_primary >= 0.0):
            raise TaskDefinitionError(
                f"AdaptiveGain.min_primary must be finite and >= 0, got {self.min_primary!r}")

    def gain(self, cap: float, primary_norm: float, null_norm: float) -> float:
        """The rule above, given the W-norms of the primary and unit null-space motions."""
        if cap == 0.0 or not null_norm > 0.0:
            return 0.0
        magnitude = self.ratio * max(primary_norm, self.min_primary) / null_norm
        return math.copysign(min(abs(cap), magnitude), cap)


@dataclass(frozen=True)
class Objective:
    """A performance-index gradient projected into the null space with gain ``gain``.

    ``gradient`` is ``grad mu`` (2n,); a positive gain increases ``mu``, a negative one
    decreases it (eq. GPM_equation). ``adaptive`` (an :class:`AdaptiveGain`) makes the solver
    choose ``alpha`` by that rule with ``|gain|`` as a cap. ``value`` is ``mu`` itself.
    """

    gradient: np.ndarray
    gain: float
    adaptive: AdaptiveGain | None = None
    value: float = math.nan
    name: str = "objective"

    def __post_init__(self) -> None:
        g = np.atleast_1d(_float_array(self.gradient, "Objective.gradient"))
        if g.ndim != 1:
            raise TaskDefinitionError(f"Objective.gradient must be a vector, got {g.shape}")
        object.__setattr__(self, "gradient", g)
        if not math.isfinite(float(self.gain)):
            raise TaskDefinitionError(f"Objective.gain must be finite, got {self.gain!r}")
        object.__setattr__(self, "gain", float(self.gain))


@dataclass(frozen=True)
class BodyPoint:
    """Kinematics of one body point, looked up by arc length (see :meth:`Task.body_point`).

    ``J`` (6 x 2n spatial twist Jacobian), ``Jp`` (3 x 2n, ``dp/dq``), ``dJ`` / ``dJp`` their
    q-derivatives (``None`` without Hessians).
    """

    s: float
    position: np.ndarray
    rotation: np.ndarray
    J: np.ndarray
    Jp: np.ndarray
    dJ: np.ndarray | None = field(default=None, repr=False)
    dJp: np.ndarray | None = field(default=None, repr=False)

    @property
    def tangent(self) -> np.ndarray:
        """Backbone tangent ``R e3``."""
        return self.rotation[:, 2].copy()


class Task:
    """Base class of the task objects: a name, validation helpers and protocol defaults.

    Subclasses override whichever of :meth:`points`, :meth:`equality`, :meth:`weight`,
    :meth:`objective` and :meth:`inequality` they provide.
    """

    #: Whether the task needs the q-derivatives of the Jacobians.
    needs_hessians: bool = False

    def __init__(self, *, name: str) -> None:
        if not isinstance(name, str) or not name:
            raise TaskDefinitionError(f"a task name must be a non-empty string, got {name!r}")
        self.name = name

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"

    # ------------------------------------------------------------------ protocol defaults
    def points(self, shape: Shape) -> list[float]:
        """Arc lengths (m) of the body points this task needs Jacobians at."""
        return []

    def equality(self, kin: Kinematics, dt: float) -> Equality | None:
        """Rows ``A q-dot = b``, or ``None``."""
        return None

    def weight(self, kin: Kinematics) -> np.ndarray | None:
        """A positive-definite ``2n x 2n`` joint-velocity weight, or ``None``."""
        return None

    def objective(self, kin: Kinematics) -> Objective | None:
        """A gradient term for the null space, or ``None``."""
        return None

    def inequality(self, kin: Kinematics, dt: float) -> Inequality | None:
        """Rows ``G q-dot <= h`` and bounds, or ``None``."""
        return None

    # ------------------------------------------------------------------ helpers
    def row_names(self, *labels: str) -> tuple[str, ...]:
        """``("<name>:<label>", ...)``."""
        return tuple(f"{self.name}:{label}" for label in labels)

    @staticmethod
    def body_point(kin: Kinematics, s: float) -> BodyPoint:
        """Kinematics of the body point at arc length ``s`` (m).

        Looks ``s`` up among ``kin.points`` (within :data:`POINT_TOLERANCE`); the tip
        ``s = s_e,1`` is also found when it was not requested. Raises
        :class:`ConfigurationError` when the kinematics lack that point (compute them with
        :func:`ctrqp.tasks.prepare`, or pass ``points=[s]``).
        """
        s = float(s)
        pts = np.asarray(kin.points)
        if pts.size:
            j = int(np.argmin(np.abs(pts - s)))
            if abs(pts[j] - s) <= POINT_TOLERANCE:
                return BodyPoint(
                    s=float(pts[j]), position=kin.point_positions[j],
                    rotation=kin.point_rotations[j], J=kin.point_J[j], Jp=kin.point_Jp[j],
                    dJ=None if kin.point_dJ is None else kin.point_dJ[j],
                    dJp=None if kin.point_dJp is None else kin.point_dJp[j])
        if abs(kin.shape.length - s) <= POINT_TOLERANCE:
            tip = kin.shape.tip
            return BodyPoint(s=kin.shape.length, position=tip[:3, 3].copy(),
                             rotation=tip[:3, :3].copy(), J=kin.J, Jp=kin.Jp, dJ=kin.dJ,
                             dJp=kin.dJp)
        raise ConfigurationError(
            f"the kinematics have no body point at s = {s:.9g} m (points: {pts.tolist()}); "
            "compute them with ctrqp.tasks.prepare(...) or kinematics(..., points=[s])")


# ---------------------------------------------------------------------- validation helpers
def check_gain(value, name: str, *, low: float = 0.0, high: float = 1.0,
               low_inclusive: bool = False) -> float:
    """A finite gain in ``(low, high]`` (``[low, high]`` with ``low_inclusive``)."""
    try:
        g = float(value)
    except (TypeError, ValueError):
        raise TaskDefinitionError(f"{name} must be a number, got {value!r}") from None
    ok = math.isfinite(g) and g <= high and (g >= low if low_inclusive else g > low)
    if not ok:
        bracket = "[" if low_inclusive else "("
        raise TaskDefinitionError(f"{name} must be in {bracket}{low}, {high}], got {value!r}")
    return g


def check_positive(value, name: str, *, allow_zero: bool = False,
                   allow_inf: bool = False) -> float:
    """A positive (or non-negative) number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise TaskDefinitionError(f"{name} must be a number, got {value!r}") from None
    if math.isnan(x) or (math.isinf(x) and not allow_inf) or x < 0.0 or (x == 0.0
                                                                         and not allow_zero):
        what = ">= 0" if allow_zero else "> 0"
        raise TaskDefinitionError(f"{name} must be finite and {what}, got {value!r}")
    return x


def check_vector(value, name: str, size: int, *, unit: bool = False) -> np.ndarray:
    """A finite real vector of ``size`` entries (normalised with ``unit``)."""
    arr = _float_array(value, name)
    if arr.shape != (size,):
        raise TaskDefinitionError(f"{name} must have {size} entries, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise TaskDefinitionError(f"{name} must be finite, got {arr}")
    if unit:
        norm = float(np.linalg.norm(arr))
        if not norm > 0.0:
            raise TaskDefinitionError(f"{name} must be a non-zero direction")
        arr = arr / norm
    return arr


def check_dt(dt) -> float:
    """A finite time step > 0 (s)."""
    try:
        x = float(dt)
    except (TypeError, ValueError):
        raise ConfigurationError(f"dt must be a number of seconds, got {dt!r}") from None
    if not (math.isfinite(x) and x > 0.0):
        raise ConfigurationError(f"dt must be finite and > 0 s, got {dt!r}")
    return x
