"""Resolved rates, eq. primary_task: the W-weighted minimum-norm solution of the rows."""

from __future__ import annotations

import time

from ctrqp.solvers.base import Solver
from ctrqp.solvers.projection import check_condition, projection
from ctrqp.solvers.registry import register_solver

__all__ = ["RR"]


@register_solver("rr")
class RR(Solver):
    """``q-dot = W^-1 J^T (J W^-1 J^T)^-1 xi_d`` (eq. primary_task), the solution of
    eq. primary_opt. ``J`` / ``xi_d`` are the stacked equality rows, ``W`` the stack's weight
    (identity without a weight task). Objectives are ignored (``alpha = 0``), inequalities
    reported in ``violated``. Raises :class:`NoSolutionFound` when ``J W^-1 J^T`` has a
    condition number above ``max_condition``.
    """

    name = "rr"

    def __init__(self, *, max_condition: float = 1e10) -> None:
        self.max_condition = check_condition(max_condition, "max_condition")

    def _solve(self, problem):
        t0 = time.perf_counter()
        proj = projection(problem, self.max_condition, what="RR")
        elapsed = time.perf_counter() - t0
        alphas = {ob.name: 0.0 for ob in problem.objectives}
        return proj.primary, alphas, elapsed, {"condition": proj.condition}
