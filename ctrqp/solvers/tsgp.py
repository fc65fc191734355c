"""Task-specific gradient projection, eq. GPM_equation."""

from __future__ import annotations

import time

from ctrqp.solvers.base import Solver
from ctrqp.solvers.projection import check_condition, objective_gains, projection
from ctrqp.solvers.registry import register_solver

__all__ = ["TSGP"]


@register_solver("tsgp")
class TSGP(Solver):
    """Eq. GPM_equation:

        q-dot = W^-1 J^T (J W^-1 J^T)^-1 xi_d
                + sum_i alpha_i (I - W^-1 J^T (J W^-1 J^T)^-1 J) W^-1 grad mu_i

    with the stacked equality rows ``J q-dot = xi_d``, the stack's weight ``W`` and every
    objective's gradient and gain (the adaptive rule of :class:`ctrqp.tasks.AdaptiveGain`
    where an objective asks for it). It is the minimiser of
    ``1/2 q-dot^T W q-dot - sum_i alpha_i grad mu_i^T q-dot`` subject to the rows (see
    :class:`ctrqp.solvers.QP`). Inequalities are not honoured, only reported in
    ``violated``. Raises :class:`NoSolutionFound` when ``J W^-1 J^T`` has a condition number
    above ``max_condition``.
    """

    name = "tsgp"

    def __init__(self, *, max_condition: float = 1e10) -> None:
        self.max_condition = check_condition(max_condition, "max_condition")

    def _solve(self, problem):
        t0 = time.perf_counter()
        proj = projection(problem, self.max_condition, what="TSGP")
        alphas, nulls = objective_gains(problem, proj)
        qdot = proj.primary.copy()
        for name, v in nulls.items():
            qdot += alphas[name] * v
        elapsed = time.perf_counter() - t0
        return qdot, alphas, elapsed, {"condition": proj.condition}
