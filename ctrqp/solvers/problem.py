"""A task stack evaluated at one configuration, assembled into one problem.

Every solver gathers the stack the same way (:func:`build_problem`):

* equality rows ``A q-dot = b`` stacked in stack order (the augmented Jacobian of
  eq. primary_constr),
* the weight ``W`` = sum of the tasks' weights (their costs add), identity when none,
* the objectives (gradients and gains),
* inequalities ``G q-dot <= h`` stacked, and bounds combined to the tightest ``lb`` / ``ub``.

Non-finite rows or a weight that is not symmetric positive definite raise
:class:`~ctrqp.errors.NoSolutionFound` (carrying the problem); a stack that breaks the task
contract, or rows of the wrong shape, :class:`~ctrqp.errors.TaskDefinitionError`.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ctrqp.derivatives import Kinematics
from ctrqp.description import RobotDescription, joint_name
from ctrqp.errors import NoSolutionFound, TaskDefinitionError
from ctrqp.tasks.base import Equality, Inequality, Objective, Task, check_dt, check_stack

__all__ = ["TaskProblem", "build_problem"]


@dataclass
class TaskProblem:
    """A task stack evaluated at one configuration (all arrays float64, ``n = 2 x tubes``)."""

    n: int
    dt: float
    A: np.ndarray  # (m, n)
    b: np.ndarray  # (m,)
    eq_names: tuple[str, ...]
    W: np.ndarray  # (n, n), symmetric positive definite
    objectives: list[Objective]
    G: np.ndarray  # (p, n)
    h: np.ndarray  # (p,)
    ineq_names: tuple[str, ...]
    lb: np.ndarray | None = None  # (n,), -inf where free
    ub: np.ndarray | None = None
    lb_names: list[str] = field(default_factory=list)
    ub_names: list[str] = field(default_factory=list)
    W_cholesky: np.ndarray | None = field(default=None, repr=False)
    W_diagonal: np.ndarray | None = field(default=None, repr=False)
    joint_rows: tuple[np.ndarray, np.ndarray, tuple[str, ...]] | None = field(
        default=None, repr=False)
    """The robot's joint space over the step as rows ``(G, h, names)`` (``G q-dot <= h``)."""
    row_hessians: np.ndarray | None = field(default=None, repr=False)
    """The derivatives of the equality rows that provide them (``Equality.dA``), stacked."""
    row_cost: np.ndarray | None = field(default=None, repr=False)
    """Per equality row: 0 for a hard row, the task's ``cost`` for a soft one."""
    row_level: np.ndarray | None = field(default=None, repr=False)
    """Per equality row: the task's ``priority`` (0 is the highest)."""
    _slack_memo: list = field(default_factory=list, init=False, repr=False, compare=False)

    @property
    def has_soft_rows(self) -> bool:
        """Whether some equality row is soft."""
        return self.row_cost is not None and bool(self.row_cost.any())

    @property
    def has_levels(self) -> bool:
        """Whether the equality rows belong to several priority levels."""
        level = self.row_level
        return level is not None and level.size > 1 and bool((level != level[0]).any())

    @property
    def plain(self) -> bool:
        """Whether every equality row is hard and of one level (the paper's problem)."""
        return not (self.has_soft_rows or self.has_levels)

    @property
    def has_inequalities(self) -> bool:
        return self.G.shape[0] > 0 or self.lb is not None or self.ub is not None

    def as_dict(self) -> dict:
        """The arrays, for error reports."""
        return {"A": self.A, "b": self.b, "eq_names": self.eq_names, "W": self.W,
                "gradients": [o.gradient for o in self.objectives],
                "gains": [o.gain for o in self.objectives], "G": self.G, "h": self.h,
                "ineq_names": self.ineq_names, "lb": self.lb, "ub": self.ub, "dt": self.dt}

    def _slacks(self, qdot: np.ndarray):
        """(slack, scale, names) of every inequality row and finite bound, slack >= 0 when
        satisfied (the last ``qdot``'s kept: the active set and the violations share it)."""
        key = qdot.tobytes()
        if self._slack_memo and self._slack_memo[0] == key:
            return self._slack_memo[1]
        self._slack_memo[:] = [key, self._slack_values(qdot)]
        return self._slack_memo[1]

    def _slack_values(self, qdot: np.ndarray):
        parts: list[np.ndarray] = []
        scales: list[np.ndarray] = []
        names: list[str] = []
        if self.G.shape[0]:
            parts.append(self.h - self.G @ qdot)
            scales.append(self.h)
            names += self.ineq_names
        for bound, sign, bnames in ((self.ub, 1.0, self.ub_names),
                                    (self.lb, -1.0, self.lb_names)):
            if bound is None:
                continue
            finite = np.flatnonzero(np.isfinite(bound))
            parts.append(sign * (bound[finite] - qdot[finite]))
            scales.append(bound[finite])
            names += [bnames[k] for k in finite]
        if not parts:
            return np.zeros(0), np.zeros(0), names
        return np.concatenate(parts), 1.0 + np.abs(np.concatenate(scales)), names

    def violations(self, qdot: np.ndarray, tol: float = 1e-9) -> tuple[str, ...]:
        """Names of the inequalities and bounds ``qdot`` violates by more than ``tol``
        (relative to ``1 + |bound|``)."""
        slack, scale, names = self._slacks(qdot)
        return tuple(names[i] for i in np.flatnonzero(slack < -tol * scale))

    def active_set(self, qdot: np.ndarray, tol: float) -> tuple[str, ...]:
        """Names of the inequalities and bounds with slack below ``tol (1 + |bound|)``."""
        slack, scale, names = self._slacks(qdot)
        return tuple(names[i] for i in np.flatnonzero(slack <= tol * scale))

    def residual(self, qdot: np.ndarray) -> float:
        """``||A qdot - b||_2``."""
        return float(np.linalg.norm(self.A @ qdot - self.b)) if self.A.shape[0] else 0.0


def _finite(arr, what: str, partial: dict) -> None:
    # a finite sum proves every entry finite; only an inf/NaN sum needs the full check
    if arr is not None and not np.isfinite(arr.sum()) and not np.isfinite(arr).all():
        raise NoSolutionFound(f"{what} has non-finite entries: {arr}", problem=partial)


@functools.lru_cache(maxsize=256)
def _qualified(names: tuple[str, ...], task: str) -> tuple[str, ...]:
    return tuple(nm if nm.startswith(f"{task}:") else f"{task}:{nm}" for nm in names)


class _Assembly:
    """The parts of a :class:`TaskProblem` as the tasks add them."""

    def __init__(self, n: int, partial: dict) -> None:
        self.n = n
        self.partial = partial
        self.A: list[np.ndarray] = []
        self.b: list[np.ndarray] = []
        self.dA: list[np.ndarray] = []
        self.cost: list[float] = []
        self.level: list[int] = []
        self.eq_names: list[str] = []
        self.W: np.ndarray | None = None
        self.objectives: list[Objective] = []
        self.G: list[np.ndarray] = []
        self.h: list[np.ndarray] = []
        self.ineq_names: list[str] = []
        self.lb: np.ndarray | None = None
        self.ub: np.ndarray | None = None
        self.lb_names = [""] * n
        self.ub_names = [""] * n
        partial.update(A=self.A, b=self.b, G=self.G, h=self.h, objectives=self.objectives)

    def equality(self, eq: Equality, name: str, task: Task) -> None:
        if eq.A.shape[1] != self.n:
            raise TaskDefinitionError(
                f"task {name!r}: equality rows have {eq.A.shape[1]} columns for {self.n} "
                "joints")
        _finite(eq.A, f"task {name!r}: equality matrix A", self.partial)
        _finite(eq.b, f"task {name!r}: equality target b", self.partial)
        self.A.append(eq.A)
        self.b.append(eq.b)
        self.cost += [task.cost if task.soft else 0.0] * eq.A.shape[0]
        self.level += [task.priority] * eq.A.shape[0]
        if eq.dA is not None:
            self.dA.append(eq.dA)
        self.eq_names += _qualified(eq.names, name)

    def weight(self, wt, name: str) -> None:
        wt = np.asarray(wt, dtype=np.float64)
        if wt.shape != (self.n, self.n):
            raise TaskDefinitionError(
                f"task {name!r}: weight must be {self.n} x {self.n}, got {wt.shape}")
        _finite(wt, f"task {name!r}: weight", self.partial)
        self.W = wt.copy() if self.W is None else self.W + wt

    def objective(self, ob: Objective, name: str) -> None:
        if ob.gradient.shape != (self.n,):
            raise TaskDefinitionError(
                f"task {name!r}: gradient must have {self.n} entries, got {ob.gradient.shape}")
        _finite(ob.gradient, f"task {name!r}: gradient", self.partial)
        if ob.name != name:
            ob = Objective(ob.gradient, ob.gain, adaptive=ob.adaptive, value=ob.value,
                           name=name)
        self.objectives.append(ob)

    def inequality(self, iq: Inequality, name: str) -> None:
        if iq.G is not None and iq.h is not None:
            if iq.G.shape[1] != self.n:
                raise TaskDefinitionError(
                    f"task {name!r}: inequality rows have {iq.G.shape[1]} columns for "
                    f"{self.n} joints")
            _finite(iq.G, f"task {name!r}: inequality matrix G", self.partial)
            if np.isnan(iq.h).any():
                raise NoSolutionFound(f"task {name!r}: inequality bound h is NaN",
                                      problem=self.partial)
            self.G.append(iq.G)
            self.h.append(iq.h)
            self.ineq_names += _qualified(iq.names, name)
        for key, arr in (("lb", iq.lb), ("ub", iq.ub)):
            if arr is not None:
                self._bound(key, arr, name)

    def _bound(self, key: str, arr: np.ndarray, name: str) -> None:
        if arr.shape != (self.n,):
            raise TaskDefinitionError(
                f"task {name!r}: {key} must have {self.n} entries, got {arr.shape}")
        if np.isnan(arr).any():
            raise NoSolutionFound(f"task {name!r}: bound {key} is NaN", problem=self.partial)
        lower = key == "lb"
        current = getattr(self, key)
        if current is None:
            current = np.full(self.n, -np.inf if lower else np.inf)
            setattr(self, key, current)
        names: list[str] = self.lb_names if lower else self.ub_names
        for k in np.flatnonzero(arr > current if lower else arr < current):
            current[k] = arr[k]
            names[k] = f"{name}:{joint_name(int(k))}_{'min' if lower else 'max'}"

    def problem(self, dt: float) -> TaskProblem:
        n = self.n
        W = np.eye(n) if self.W is None else 0.5 * (self.W + self.W.T)
        return TaskProblem(
            n=n, dt=dt, A=_stacked(self.A, (0, n)), b=_stacked(self.b, (0,)),
            eq_names=tuple(self.eq_names), W=W, objectives=self.objectives,
            G=_stacked(self.G, (0, n)), h=_stacked(self.h, (0,)),
            ineq_names=tuple(self.ineq_names), lb=self.lb, ub=self.ub,
            lb_names=self.lb_names, ub_names=self.ub_names,
            row_hessians=np.concatenate(self.dA) if self.dA else None,
            row_cost=np.array(self.cost), row_level=np.array(self.level, dtype=int))


def _stacked(blocks: list[np.ndarray], empty: tuple[int, ...]) -> np.ndarray:
    """The blocks (rows or vectors) one after the other; a single block as it is."""
    if len(blocks) == 1:
        return blocks[0]
    return np.concatenate(blocks) if blocks else np.zeros(empty)


def _factor_weight(problem: TaskProblem) -> TaskProblem:
    """Set ``W_cholesky`` (and ``W_diagonal`` for a diagonal ``W``); raises when ``W`` is not
    positive definite."""
    W = problem.W
    d = np.diagonal(W)
    if np.count_nonzero(W) == np.count_nonzero(d):  # diagonal: the common case
        if not (d > 0.0).all():
            raise NoSolutionFound(f"the joint weight W is not positive definite (diagonal "
                                  f"{d})", problem=problem.as_dict())
        problem.W_cholesky = np.diag(np.sqrt(d))
        problem.W_diagonal = d.copy()
        return problem
    try:
        problem.W_cholesky = np.linalg.cholesky(W)
    except np.linalg.LinAlgError:
        raise NoSolutionFound("the joint weight W is not positive definite (eigenvalues "
                              f"{np.linalg.eigvalsh(W)})", problem=problem.as_dict()) from None
    return problem


def build_problem(kin: Kinematics, stack: Sequence[Task], dt: float) -> TaskProblem:
    """Evaluate every task of ``stack`` at ``kin`` and assemble a :class:`TaskProblem`."""
    dt = check_dt(dt)
    tasks = check_stack(stack)
    q = np.asarray(kin.q, dtype=np.float64)
    partial: dict = {"q": q, "dt": dt}
    _finite(q, "the joint vector q", partial)
    parts = _Assembly(q.shape[0], partial)
    for task in tasks:
        name = task.name
        eq = task.equality(kin, dt)
        if eq is not None:
            parts.equality(eq, name, task)
        wt = task.weight(kin)
        if wt is not None:
            parts.weight(wt, name)
        ob = task.objective(kin)
        if ob is not None:
            parts.objective(ob, name)
        iq = task.inequality(kin, dt)
        if iq is not None:
            parts.inequality(iq, name)
    problem = parts.problem(dt)
    robot = getattr(kin, "robot", None)  # synthetic kinematics may have no robot
    if isinstance(robot, RobotDescription) and robot.dof == problem.n:
        G, h = robot.joint_space.step_rows(q, dt)
        problem.joint_rows = (G, h, _qualified(robot.joint_space.names, "joint_space"))
    return _factor_weight(problem)
