"""Soft rows and priority levels: the QP resolved lexicographically.

The levels are the tasks' ``priority`` values, 0 first. With a single level of hard rows the
QP is the paper's TSGP written as a QP (:class:`ctrqp.solvers.QP`); otherwise:

1. **Level 0**: its hard rows are constraints; its soft rows are minimised,
   ``min 1/2 sum_r cost_r ||A_r q-dot - b_r||^2 + rho/2 q-dot^T W q-dot`` subject to the hard
   rows and every inequality, and the values ``A_r q-dot`` they reach are kept from then on.
2. **Each lower level** ``k``, in order: all its rows (hard with weight 1, soft with their
   ``cost``) are minimised in the same way, subject to everything kept from the levels above
   (their residuals stay what they were) and the inequalities; their values are kept.
3. **Last**, the paper's objective ``min 1/2 q-dot^T W q-dot - sum_i alpha_i grad mu_i^T
   q-dot`` (eq. GPM_equation) in the freedom that is left.

``rho`` (:data:`REGULARISATION` times the ratio of the level's and ``W``'s largest diagonal
entries) is the small regularisation that keeps every level strictly convex: a level that is
rank-deficient in the freedom left gets its minimum-W-norm least-squares solution.

**Rank.** What a level keeps is an orthonormal basis of the part of its rows' span that the
levels above do not already fix: the right singular vectors of ``A_k (I - F^T F)`` (``F`` the
kept basis) whose singular values exceed :data:`RANK_TOLERANCE` times ``A_k``'s largest. A
row a level above already fixes adds nothing; a level has no effect once the levels above
leave it no freedom.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ctrqp.solvers.problem import TaskProblem

__all__ = ["RANK_TOLERANCE", "REGULARISATION", "lexicographic"]

REGULARISATION = 1e-9
"""Relative weight of ``q-dot^T W q-dot`` in a level's least-squares objective."""

RANK_TOLERANCE = 1e-9
"""Relative singular-value threshold of the rows a level keeps."""

QPSolve = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``solve(P, q, A_eq, b_eq) -> x`` with the problem's inequalities."""


def _basis(F: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the row space of ``F`` (rows)."""
    if F.shape[0] == 0:
        return F
    _, s, Vt = np.linalg.svd(F, full_matrices=False)
    return Vt[s > RANK_TOLERANCE * max(float(s[0]), 1e-300)]


def _new_rows(A: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """Orthonormal rows spanning what ``A`` adds to the kept row space."""
    B = A - (A @ kept.T) @ kept if kept.shape[0] else A
    if B.shape[0] == 0:
        return B
    _, s, Vt = np.linalg.svd(B, full_matrices=False)
    scale = max(float(np.linalg.norm(A, 2)), 1e-300)
    return Vt[s > RANK_TOLERANCE * scale]


def _least_squares(problem: TaskProblem, rows: np.ndarray, weights: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``(P, q)`` of ``1/2 sum_r w_r ||A_r x - b_r||^2 + rho/2 x^T W x``."""
    A, b = problem.A[rows], problem.b[rows]
    H = A.T @ (weights[:, None] * A)
    rho = REGULARISATION * max(float(np.max(np.diag(H))), 1e-300) / float(
        np.max(np.diag(problem.W)))
    return H + rho * problem.W, -(A.T @ (weights * b))


def lexicographic(problem: TaskProblem, g: np.ndarray, solve: QPSolve) -> np.ndarray:
    """The joint velocity of the module notes; ``g = sum_i alpha_i grad mu_i``."""
    cost = problem.row_cost if problem.row_cost is not None else np.zeros(len(problem.b))
    level = problem.row_level if problem.row_level is not None else np.zeros(len(problem.b),
                                                                             dtype=int)
    n = problem.n
    levels = sorted(set(level.tolist()))
    hard0 = (level == levels[0]) & (cost == 0.0) if levels else np.zeros(0, dtype=bool)
    eq_A, eq_b = problem.A[hard0], problem.b[hard0]
    kept = _basis(eq_A)
    for k, lv in enumerate(levels):
        rows = (level == lv) & ~hard0 if k == 0 else level == lv
        if not np.any(rows):
            continue
        weights = np.where(cost[rows] > 0.0, cost[rows], 1.0)
        P, q = _least_squares(problem, rows, weights)
        x = solve(P, q, eq_A, eq_b)
        new = _new_rows(problem.A[rows], kept)
        if new.shape[0]:
            eq_A = np.vstack([eq_A, new])
            eq_b = np.concatenate([eq_b, new @ x])
            kept = np.vstack([kept, new])
    if eq_A.shape[0] == 0:
        eq_A, eq_b = np.zeros((0, n)), np.zeros(0)
    return solve(problem.W, -g, eq_A, eq_b)
