"""Closed-form pieces shared by the solvers: the weighted pseudo-inverse of the equality rows
(eq. primary_task), the null-space projector and the objectives' gains (eq. GPM_equation)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ctrqp.errors import NoSolutionFound, TaskDefinitionError
from ctrqp.solvers.problem import TaskProblem

__all__ = ["Projection", "check_condition", "objective_gains", "projection", "w_inverse",
           "w_norm"]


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
    L = _cholesky(problem)
    Linv = np.linalg.solve(L, np.eye(problem.n))
    return Linv.T @ Linv


def w_norm(problem: TaskProblem, x: np.ndarray) -> float:
    """``sqrt(x^T W x)``."""
    return float(np.linalg.norm(_cholesky(problem).T @ x))


def _cholesky(problem: TaskProblem) -> np.ndarray:
    if problem.W_cholesky is None:
        raise NoSolutionFound("the problem's weight was not factorised (use build_problem)",
                              problem=problem.as_dict())
    return problem.W_cholesky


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
    pinv, primary, cond = _weighted_pinv(Winv, A, problem.b, max_condition, robust)
    if not cond <= max_condition and not robust:
        raise NoSolutionFound(
            f"{what}: J W^-1 J^T ({A.shape[0]} x {A.shape[0]}) is singular or "
            f"ill-conditioned (condition number {cond:.3g} > {max_condition:.3g}); the "
            f"rows {list(problem.eq_names)} are dependent or more than the {n} joints can "
            "serve: use DLS, drop rows or move away from the singularity",
            problem=problem.as_dict())
    return Projection(Winv, pinv, primary, cond, A)


@njit(cache=True)
def _weighted_pinv(Winv: np.ndarray, A: np.ndarray, b: np.ndarray, max_condition: float,
                   robust: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """``(J#, J# b, cond(A W^-1 A^T))``; ``J#`` from the pseudo-inverse where the condition
    number exceeds ``max_condition`` and ``robust``, empty where it does and not ``robust``."""
    WAt = Winv @ A.T
    M = A @ WAt
    M = 0.5 * (M + M.T)
    ev = np.linalg.eigvalsh(M)  # M is symmetric positive semi-definite
    cond = ev[-1] / ev[0] if ev[0] > 0.0 else np.inf
    if cond <= max_condition:
        pinv = WAt @ np.linalg.inv(M)
    elif robust:
        pinv = WAt @ np.linalg.pinv(M)
    else:
        return np.zeros((A.shape[1], 0)), np.zeros(A.shape[1]), cond
    return pinv, pinv @ b, cond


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
