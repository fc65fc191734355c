"""The solver base class and the assembly of a task stack into one problem.

Every solver gathers the stack the same way (:func:`build_problem`):

* equality rows ``A q-dot = b`` stacked in stack order (the augmented Jacobian of
  eq. primary_constr),
* the weight ``W`` = sum of the tasks' weights (their costs add), identity when none,
* the objectives (gradients and gains),
* inequalities ``G q-dot <= h`` stacked, and bounds combined to the tightest ``lb`` / ``ub``.

Non-finite rows, a weight that is not symmetric positive definite or a wrong shape raise
:class:`NoSolutionFound` (carrying the problem) or :class:`TaskDefinitionError`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ctrqp.errors import NoSolutionFound, TaskDefinitionError
from ctrqp.solvers.result import SolverResult
from ctrqp.tasks.base import Objective, check_dt

__all__ = ["Solver", "TaskProblem", "build_problem", "joint_name"]


def joint_name(k: int) -> str:
    """``alpha_i`` / ``beta_i`` for index ``k`` of ``q``."""
    return f"{'alpha' if k % 2 == 0 else 'beta'}_{k // 2 + 1}"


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
        satisfied."""
        parts, scales, names = [], [], []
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


def _task_name(task, i: int) -> str:
    name = getattr(task, "name", None)
    return name if isinstance(name, str) and name else f"task{i}"


def _finite(arr, what: str, partial: dict) -> None:
    # a finite sum proves every entry finite; only an inf/NaN sum needs the full check
    if arr is not None and not np.isfinite(arr.sum()) and not np.all(np.isfinite(arr)):
        raise NoSolutionFound(f"{what} has non-finite entries: {arr}", problem=partial)


def build_problem(kin, stack: Sequence, dt: float) -> TaskProblem:
    """Evaluate every task of ``stack`` at ``kin`` and assemble a :class:`TaskProblem`."""
    dt = check_dt(dt)
    q = np.asarray(kin.q, dtype=np.float64)
    n = q.shape[0]
    partial: dict = {"q": q, "dt": dt}
    _finite(q, "the joint vector q", partial)
    if isinstance(stack, (str, bytes)) or not isinstance(stack, Sequence):
        raise TaskDefinitionError(f"stack must be a list of tasks, got {stack!r}")
    names = [_task_name(t, i) for i, t in enumerate(stack)]
    seen = set()
    for name in names:
        if name in seen:
            raise TaskDefinitionError(
                f"two tasks in the stack are named {name!r}: give them distinct names")
        seen.add(name)

    A_rows, b_rows, eq_names = [], [], []
    W = None
    objectives: list[Objective] = []
    G_rows, h_rows, ineq_names = [], [], []
    lb = ub = None
    lb_names = [""] * n
    ub_names = [""] * n
    partial.update(A=A_rows, b=b_rows, G=G_rows, h=h_rows, objectives=objectives)

    for task, name in zip(stack, names, strict=True):
        eq = getattr(task, "equality", None)
        eq = eq(kin, dt) if eq is not None else None
        if eq is not None:
            if eq.A.shape[1] != n:
                raise TaskDefinitionError(
                    f"task {name!r}: equality rows have {eq.A.shape[1]} columns for {n} joints")
            _finite(eq.A, f"task {name!r}: equality matrix A", partial)
            _finite(eq.b, f"task {name!r}: equality target b", partial)
            A_rows.append(eq.A)
            b_rows.append(eq.b)
            eq_names += [nm if nm.startswith(f"{name}:") else f"{name}:{nm}" for nm in eq.names]
        wt = getattr(task, "weight", None)
        wt = wt(kin) if wt is not None else None
        if wt is not None:
            wt = np.asarray(wt, dtype=np.float64)
            if wt.shape != (n, n):
                raise TaskDefinitionError(
                    f"task {name!r}: weight must be {n} x {n}, got {wt.shape}")
            _finite(wt, f"task {name!r}: weight", partial)
            W = wt.copy() if W is None else W + wt
        ob = getattr(task, "objective", None)
        ob = ob(kin) if ob is not None else None
        if ob is not None:
            if ob.gradient.shape != (n,):
                raise TaskDefinitionError(
                    f"task {name!r}: gradient must have {n} entries, got {ob.gradient.shape}")
            _finite(ob.gradient, f"task {name!r}: gradient", partial)
            if ob.name != name:
                ob = Objective(ob.gradient, ob.gain, adaptive=ob.adaptive, value=ob.value,
                               name=name)
            objectives.append(ob)
        iq = getattr(task, "inequality", None)
        iq = iq(kin, dt) if iq is not None else None
        if iq is not None:
            if iq.G is not None:
                if iq.G.shape[1] != n:
                    raise TaskDefinitionError(
                        f"task {name!r}: inequality rows have {iq.G.shape[1]} columns for {n} "
                        "joints")
                _finite(iq.G, f"task {name!r}: inequality matrix G", partial)
                if np.any(np.isnan(iq.h)):
                    raise NoSolutionFound(f"task {name!r}: inequality bound h is NaN",
                                          problem=partial)
                G_rows.append(iq.G)
                h_rows.append(iq.h)
                ineq_names += [nm if nm.startswith(f"{name}:") else f"{name}:{nm}"
                               for nm in iq.names]
            for key, arr in (("lb", iq.lb), ("ub", iq.ub)):
                if arr is None:
                    continue
                if arr.shape != (n,):
                    raise TaskDefinitionError(
                        f"task {name!r}: {key} must have {n} entries, got {arr.shape}")
                if np.any(np.isnan(arr)):
                    raise NoSolutionFound(f"task {name!r}: bound {key} is NaN",
                                          problem=partial)
                if key == "lb":
                    if lb is None:
                        lb = np.full(n, -np.inf)
                    for k in np.flatnonzero(arr > lb):
                        lb[k] = arr[k]
                        lb_names[k] = f"{name}:{joint_name(k)}_min"
                else:
                    if ub is None:
                        ub = np.full(n, np.inf)
                    for k in np.flatnonzero(arr < ub):
                        ub[k] = arr[k]
                        ub_names[k] = f"{name}:{joint_name(k)}_max"

    A = np.vstack(A_rows) if A_rows else np.zeros((0, n))
    b = np.concatenate(b_rows) if b_rows else np.zeros(0)
    G = np.vstack(G_rows) if G_rows else np.zeros((0, n))
    h = np.concatenate(h_rows) if h_rows else np.zeros(0)
    W = np.eye(n) if W is None else 0.5 * (W + W.T)
    problem = TaskProblem(n=n, dt=dt, A=A, b=b, eq_names=tuple(eq_names), W=W,
                          objectives=objectives, G=G, h=h, ineq_names=tuple(ineq_names),
                          lb=lb, ub=ub, lb_names=lb_names, ub_names=ub_names)
    d = np.diagonal(W)
    if np.count_nonzero(W) == np.count_nonzero(d):  # diagonal: the common case
        if not np.all(d > 0.0):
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


class Solver:
    """Base class: ``solve(kin, stack, dt) -> SolverResult``.

    Subclasses implement ``_solve(problem) -> (qdot, alphas, backend_time, info)`` and set
    ``name``.
    """

    name = "solver"

    def solve(self, kin, stack: Sequence, dt: float) -> SolverResult:
        """Joint velocity for ``stack`` at the kinematics ``kin`` over a step ``dt`` (s)."""
        start = time.perf_counter()
        problem = build_problem(kin, stack, dt)
        qdot, alphas, backend_time, info = self._solve(problem)
        qdot = np.asarray(qdot, dtype=np.float64)
        if qdot.shape != (problem.n,) or not np.all(np.isfinite(qdot)):
            raise NoSolutionFound(f"{self.name} produced a non-finite joint velocity {qdot}",
                                  problem=problem.as_dict())
        active = problem.eq_names + self._active_inequalities(problem, qdot)
        first = problem.objectives[0].name if problem.objectives else None
        return SolverResult(
            qdot=qdot, solver=self.name, active=active, residual=problem.residual(qdot),
            alpha=float(alphas.get(first, 0.0)) if first is not None else 0.0,
            alphas=dict(alphas), values={o.name: float(o.value) for o in problem.objectives},
            violated=problem.violations(qdot), solve_time=time.perf_counter() - start,
            backend_time=backend_time, problem=problem, info=info)

    def _active_inequalities(self, problem: TaskProblem, qdot: np.ndarray) -> tuple[str, ...]:
        return ()

    def _solve(self, problem: TaskProblem):  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


# ---------------------------------------------------------------------- closed-form pieces
def check_condition(value, name: str) -> float:
    """A condition-number limit > 1."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise TaskDefinitionError(f"{name} must be a number, got {value!r}") from None
    if not x > 1.0 or math.isnan(x):
        raise TaskDefinitionError(f"{name} must be > 1, got {value!r}")
    return x


def w_inverse(problem: TaskProblem) -> np.ndarray:
    """``W^-1`` (from the diagonal or the Cholesky factor)."""
    if problem.W_diagonal is not None:
        return np.diag(1.0 / problem.W_diagonal)
    L = problem.W_cholesky
    Linv = np.linalg.solve(L, np.eye(problem.n))
    return Linv.T @ Linv


def w_norm(problem: TaskProblem, x: np.ndarray) -> float:
    """``sqrt(x^T W x)``."""
    return float(np.linalg.norm(problem.W_cholesky.T @ x))


@dataclass
class Projection:
    """Weighted pseudo-inverse pieces: ``Winv``, ``J# = W^-1 A^T (A W^-1 A^T)^-1`` (n x m),
    the primary motion ``J# b`` and the condition number of ``A W^-1 A^T``."""

    Winv: np.ndarray
    pinv: np.ndarray
    primary: np.ndarray
    condition: float
    A: np.ndarray

    def null(self, v: np.ndarray) -> np.ndarray:
        """``(I - J# A) v``."""
        if self.A.shape[0] == 0:
            return v
        return v - self.pinv @ (self.A @ v)


def projection(problem: TaskProblem, max_condition: float, *, what: str,
               robust: bool = False) -> Projection:
    """Eq. primary_task pieces; raises :class:`NoSolutionFound` when ``A W^-1 A^T`` has a
    condition number above ``max_condition`` (``robust`` uses a pseudo-inverse instead)."""
    Winv = w_inverse(problem)
    A, n = problem.A, problem.n
    if A.shape[0] == 0:
        return Projection(Winv, np.zeros((n, 0)), np.zeros(n), 1.0, A)
    WAt = Winv @ A.T
    M = A @ WAt
    M = 0.5 * (M + M.T)
    ev = np.linalg.eigvalsh(M)  # M is symmetric positive semi-definite
    cond = float(ev[-1] / ev[0]) if ev[0] > 0.0 else np.inf
    if not cond <= max_condition:
        if not robust:
            raise NoSolutionFound(
                f"{what}: J W^-1 J^T ({M.shape[0]} x {M.shape[0]}) is singular or "
                f"ill-conditioned (condition number {cond:.3g} > {max_condition:.3g}); the "
                f"rows {list(problem.eq_names)} are dependent or more than the {n} joints can "
                "serve: use DLS, drop rows or move away from the singularity",
                problem=problem.as_dict())
        pinv = WAt @ np.linalg.pinv(M)
    else:
        pinv = WAt @ np.linalg.inv(M)
    return Projection(Winv, pinv, pinv @ problem.b, cond, A)


def objective_gains(problem: TaskProblem, proj: Projection | None
                    ) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """The gain of every objective (the adaptive rule where asked) and, when ``proj`` is
    given, each objective's null-space motion per unit gain ``N W^-1 grad``."""
    alphas: dict[str, float] = {}
    nulls: dict[str, np.ndarray] = {}
    for ob in problem.objectives:
        if proj is None:
            alphas[ob.name] = ob.gain
            continue
        v = proj.null(proj.Winv @ ob.gradient)
        nulls[ob.name] = v
        if ob.adaptive is None:
            alphas[ob.name] = ob.gain
        else:
            alphas[ob.name] = ob.adaptive.gain(ob.gain, w_norm(problem, proj.primary),
                                               w_norm(problem, v))
    return alphas, nulls
