"""The task contract: the base class every task derives from and the small typed results
tasks return.

A task is a :class:`Task` with a ``name`` and any of the following (the base class returns
``None`` / ``[]`` for the ones a task does not override):

``points(shape) -> list[float]``
    Arc lengths of the body points whose Jacobians the task needs. A solver given a
    :class:`~ctrqp.configuration.Configuration` computes the kinematics with the union of
    every task's points (:func:`ctrqp.tasks.stack_kinematics`).
``needs_hessians``
    ``True`` when the task needs ``dJ/dq`` (manipulability gradients);
    ``needs_compliance_hessians`` also ``dC/dq`` (compliance indices).
``equality(kin, dt) -> Equality | None``
    Rows ``A q-dot = b`` (eq. primary_constr).
``weight(kin) -> np.ndarray | None``
    A symmetric positive-definite ``2n x 2n`` weight ``W(q)`` (eq. primary_cost). Several
    weights in one stack are summed (their costs add).
``objective(kin) -> Objective | None``
    A performance-index gradient ``grad mu`` and a gain ``alpha`` (eq. GPM_equation).
``inequality(kin, dt) -> Inequality | None``
    Rows ``G q-dot <= h`` and bounds ``lb <= q-dot <= ub``.
``admits(shape) -> bool``
    Whether a step that ended at ``shape`` is acceptable (the loop re-plans it otherwise).

**Gain.** Every task's ``gain`` means one thing: the multiplier on what the task asks for in
one step. A task that yields rows asks, at gain 1, for the velocity that closes its error (or
the remaining distance to a limit) in one step ``dt`` to first order, so at gain ``g`` it
closes the fraction ``g`` of it per step (``gain`` in (0, 1]); an objective asks for the
null-space motion ``W^-1 grad mu`` per unit gain, so its gain is the ``alpha`` of eq.
GPM_equation (its sign says whether the index is increased or decreased).

**Task files.** A task class is available in task files under its :attr:`Task.type_name`
(the registry is :func:`task_types`); :attr:`Task.file_inputs` names the constructor
arguments a scenario fills in itself (the robot, the obstacle cloud, the target).

**Hard, soft, priorities.** A task's equality rows are *hard* by default (constraints, the
paper's form) or ``soft`` (``cost * ||A q-dot - b||^2`` in the QP's objective), and belong to
the level ``priority`` (0 is the highest; the QP resolves levels lexicographically,
:mod:`ctrqp.solvers.hierarchy`). The closed-form solvers take hard rows of one level only.

**Trajectories.** Tasks that follow the trajectory (:attr:`Task.tracks_trajectory`) are
re-targeted every step through :meth:`Task.set_target`, and only through it.

Tasks look up their body point's Jacobian in the kinematics by arc length with
:meth:`Task.body_point`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ctrqp.configuration import POINT_TOLERANCE, BodyPoint, body_point, check_dt
from ctrqp.errors import TaskDefinitionError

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
    "check_dt",
    "check_stack",
    "task_types",
]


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
    """Rows ``A q-dot = b`` of a task; ``names`` labels each row (for reports).

    ``dA`` (optional, m x 2n x 2n) holds the rows' derivatives ``dA[r, :, k] = d A_r / d q_k``
    (e.g. ``dJp`` for tip rows), which bound the second-order drift of null-space motion
    (:func:`ctrqp.solvers.saturation.drift_scale`).
    """

    A: np.ndarray
    b: np.ndarray
    names: tuple[str, ...] = ()
    dA: np.ndarray | None = None

    def __post_init__(self) -> None:
        A, b, names = _rows("Equality", "A", self.A, "b", self.b, self.names)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "names", names)
        if self.dA is not None:
            dA = _float_array(self.dA, "Equality.dA", (A.shape[0], A.shape[1], A.shape[1]))
            object.__setattr__(self, "dA", dA)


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
    null-space motion per unit gain (``N = I - W^-1 J^T (J W^-1 J^T)^-1 J``), the gain is::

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


class Task:
    """Base class of the task objects: a name, the protocol defaults and helpers.

    Subclasses override whichever of :meth:`points`, :meth:`equality`, :meth:`weight`,
    :meth:`objective` and :meth:`inequality` they provide.
    """

    #: Whether the task needs the q-derivatives of the Jacobians.
    needs_hessians: ClassVar[bool] = False
    #: Whether it needs those of the compliance too (an instance may set it).
    needs_compliance_hessians: bool = False
    #: Whether the task needs the elastic stability measure and its gradient.
    needs_stability: ClassVar[bool] = False
    #: The task's type in task files (``[[tasks]] type = ...``); ``None``: not in files.
    type_name: ClassVar[str | None] = None
    #: Constructor arguments a scenario fills in (``"robot"``, ``"obstacles"``, ``"target"``).
    file_inputs: ClassVar[tuple[str, ...]] = ()
    #: Whether the task follows the trajectory (re-targeted with :meth:`set_target`).
    tracks_trajectory: ClassVar[bool] = False

    def __init__(self, *, name: str, soft: bool = False, cost: float = 1.0,
                 priority: int = 0) -> None:
        if not isinstance(name, str) or not name:
            raise TaskDefinitionError(f"a task name must be a non-empty string, got {name!r}")
        self.name = name
        if not isinstance(soft, (bool, np.bool_)):
            raise TaskDefinitionError(f"task {name!r}: soft must be True or False, got {soft!r}")
        self.soft = bool(soft)
        self.cost = check_positive(cost, f"task {name!r}: cost")
        if isinstance(priority, bool) or not isinstance(priority, (int, np.integer)) \
                or priority < 0:
            raise TaskDefinitionError(
                f"task {name!r}: priority must be an integer >= 0 (0 is the highest), got "
                f"{priority!r}")
        self.priority = int(priority)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"

    @property
    def recorded_index(self) -> str | None:
        """The name of the index of :mod:`ctrqp.indices` that measures what this task
        optimises, ``None`` when it optimises nothing recorded (the default): a task file
        without ``[metrics] index`` compares that of its first such task."""
        return None

    def set_target(self, target) -> None:
        """Move the task's target to the trajectory point ``target`` (m); only tasks with
        :attr:`tracks_trajectory` have one."""
        raise TaskDefinitionError(f"task {self.name!r} ({type(self).__name__}) does not follow "
                                  "a trajectory")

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

    def admits(self, shape: Shape) -> bool:
        """Whether a step that ends at ``shape`` is acceptable to the task (checked by the
        control loop after the step is taken; e.g. an obstacle barrier's clearance)."""
        return True

    # ------------------------------------------------------------------ helpers
    def row_names(self, *labels: str) -> tuple[str, ...]:
        """``("<name>:<label>", ...)``."""
        return tuple(f"{self.name}:{label}" for label in labels)

    @staticmethod
    def body_point(kin: Kinematics, s: float) -> BodyPoint:
        """Kinematics of the body point at arc length ``s`` (m), see
        :func:`ctrqp.configuration.body_point`."""
        return body_point(kin, s)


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
    if not np.isfinite(arr).all():
        raise TaskDefinitionError(f"{name} must be finite, got {arr}")
    if unit:
        norm = float(np.linalg.norm(arr))
        if not norm > 0.0:
            raise TaskDefinitionError(f"{name} must be a non-zero direction")
        arr = arr / norm
    return arr


def task_types() -> dict[str, type[Task]]:
    """The task registry: every :class:`Task` subclass with a :attr:`~Task.type_name`, by that
    name (subclasses defined anywhere, once their module is imported)."""
    out: dict[str, type[Task]] = {}
    todo = list(Task.__subclasses__())
    while todo:
        cls = todo.pop()
        todo.extend(cls.__subclasses__())
        if cls.type_name is not None:
            if cls.type_name in out and out[cls.type_name] is not cls:
                raise TaskDefinitionError(
                    f"task type {cls.type_name!r} is claimed by {out[cls.type_name].__name__} "
                    f"and {cls.__name__}")
            out[cls.type_name] = cls
    return dict(sorted(out.items()))


def check_stack(stack) -> list[Task]:
    """The stack as a list after checking the contract: a non-empty sequence of :class:`Task`
    objects with distinct names. Raises :class:`~ctrqp.errors.TaskDefinitionError` naming
    the offending entry and its position."""
    if isinstance(stack, (str, bytes, Task)) or not isinstance(stack, (list, tuple)):
        raise TaskDefinitionError(f"a task stack must be a list of tasks, got {stack!r}")
    if not stack:
        raise TaskDefinitionError("the task stack is empty: give at least one task (e.g. "
                                  "TipPosition)")
    seen: set[str] = set()
    for i, task in enumerate(stack):
        if not isinstance(task, Task):
            raise TaskDefinitionError(
                f"stack entry {i} is not a task (a ctrqp.tasks.Task): {task!r}")
        if task.name in seen:
            raise TaskDefinitionError(
                f"two tasks in the stack are named {task.name!r} (entry {i}): give them "
                "distinct names")
        seen.add(task.name)
    return list(stack)
