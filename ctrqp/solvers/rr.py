"""Resolved rates, eq. primary_task: the W-weighted minimum-norm solution of the rows."""

from __future__ import annotations

import time

import numpy as np

from ctrqp.solvers.base import Solver
from ctrqp.solvers.problem import TaskProblem
from ctrqp.solvers.projection import check_condition, projection, w_inverse
from ctrqp.solvers.registry import register_solver
from ctrqp.solvers.saturation import rows, saturate
from ctrqp.tasks.base import check_positive

__all__ = ["RR"]


@register_solver("rr")
class RR(Solver):
    """Resolved rates: ``q-dot = W^-1 J^T (J W^-1 J^T)^-1 xi_d`` (eq. primary_task), the
    solution of eq. primary_opt, with the stacked equality rows ``J q-dot = xi_d`` and the
    stack's weight ``W`` (identity without a weight task). Objectives are ignored
    (``alpha = 0``).

    ``limits=True`` (the default) honours, by construction, the robot's joint space over the
    step (gamma limits, ``beta <= 0``, the base order), the stack's bounds (velocity limits)
    and inequality rows: saturation in the null space with task scaling
    (:mod:`ctrqp.solvers.saturation`, after Flacco, De Luca and Khatib 2015). Where the rows
    cannot all be met the task is scaled down (``info["scale"] < 1``); near a singularity the
    pseudo-inverse drops directions whose eigenvalue is below ``1 / max_condition`` of the
    largest instead of failing.

    ``limits=False`` is the paper's exact form: inequalities are only reported in
    ``violated``, and :class:`~ctrqp.errors.NoSolutionFound` is raised when ``J W^-1 J^T`` has
    a condition number above ``max_condition``.

    RR is the paper's baseline: one iteration per trajectory point, no step check unless
    ``step_check`` (m, see :func:`ctrqp.control.control_step`) is given.
    """

    name = "rr"

    def __init__(self, *, limits: bool = True, step_check: float | None = None,
                 max_condition: float = 1e10) -> None:
        self.limits = bool(limits)
        self.step_check = None if step_check is None else check_positive(step_check,
                                                                         "step_check")
        self.max_condition = check_condition(max_condition, "max_condition")

    def __repr__(self) -> str:
        return f"RR(limits={self.limits})"

    def _solve(self, problem: TaskProblem):
        t0 = time.perf_counter()
        alphas = {ob.name: 0.0 for ob in problem.objectives}
        if not self.limits:
            proj = projection(problem, self.max_condition, what="RR")
            return proj.primary, alphas, time.perf_counter() - t0, {"condition": proj.condition}
        bounds = rows(problem)
        sat = saturate(problem, bounds, w_inverse(problem), 1.0 / self.max_condition)
        info = {"scale": sat.scale, "saturated": [bounds.names[k] for k in sat.active]}
        return np.asarray(sat.qdot), alphas, time.perf_counter() - t0, info

    def _active_inequalities(self, problem: TaskProblem, qdot: np.ndarray) -> tuple[str, ...]:
        return problem.active_set(qdot, 1e-9) if self.limits else ()
