"""Task-specific gradient projection, eq. GPM_equation."""

from __future__ import annotations

import time

from ctrqp.solvers.base import STEP_CHECK, Solver
from ctrqp.solvers.problem import TaskProblem
from ctrqp.solvers.projection import check_condition, objective_gains, projection
from ctrqp.solvers.registry import register_solver
from ctrqp.solvers.saturation import (
    DEFAULT_MAX_DRIFT,
    drift_scale,
    objective_scale,
    rows,
    saturate,
)
from ctrqp.tasks.base import check_positive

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
    :class:`ctrqp.solvers.QP`).

    ``limits=True`` (the default) is the limit-safe form:

    * the primary motion honours the robot's joint space over the step, the stack's bounds
      and inequality rows by saturation in the null space with task scaling
      (:mod:`ctrqp.solvers.saturation`; Flacco, De Luca, Khatib, T-RO 2015);
    * the objectives' motion lies in the null space of the task rows and the saturated rows,
      scaled down to keep every row (``info["objective_scale"]``) and so that the predicted
      second-order drift it adds to the tracked rows in one step stays below ``max_drift``
      (m; :func:`~ctrqp.solvers.saturation.drift_scale`, ``info["drift_scale"]``). This is
      what keeps the null-space motion from spoiling the tracking.

    * in a control loop, the step is checked against the mechanics (``step_check``, m; see
      :func:`ctrqp.control.control_step`): where the tip lands farther than that from the
      step's first-order prediction, the step is halved and re-planned.

    ``limits=False`` is the paper's exact form: no saturation, no drift bound (``max_drift``
    unused), no step check, inequalities only reported in ``violated``, and
    :class:`~ctrqp.errors.NoSolutionFound` when ``J W^-1 J^T`` has a condition number above
    ``max_condition``.
    """

    name = "tsgp"

    def __init__(self, *, limits: bool = True, max_drift: float = DEFAULT_MAX_DRIFT,
                 step_check: float | None = STEP_CHECK, max_condition: float = 1e10) -> None:
        self.limits = bool(limits)
        self.max_drift = check_positive(max_drift, "max_drift")
        self.step_check = (None if step_check is None or not self.limits
                           else check_positive(step_check, "step_check"))
        self.max_condition = check_condition(max_condition, "max_condition")

    def __repr__(self) -> str:
        return f"TSGP(limits={self.limits}, max_drift={self.max_drift})"

    def _solve(self, problem: TaskProblem):
        t0 = time.perf_counter()
        proj = projection(problem, self.max_condition, what="TSGP", robust=self.limits)
        alphas, nulls = objective_gains(problem, proj)
        if not self.limits:
            qdot = proj.primary.copy()
            for name, v in nulls.items():
                qdot += alphas[name] * v
            return qdot, alphas, time.perf_counter() - t0, {"condition": proj.condition}
        bounds = rows(problem)
        Winv = proj.Winv
        sat = saturate(problem, bounds, Winv, 1.0 / self.max_condition)
        gradient = sum((alphas[ob.name] * ob.gradient for ob in problem.objectives),
                       start=0.0 * sat.qdot)
        motion = sat.null(Winv @ gradient)
        t = objective_scale(bounds, sat.qdot, motion)
        drift = drift_scale(problem, sat.qdot, t * motion, self.max_drift)
        scale = t * drift
        info = {"condition": proj.condition, "scale": sat.scale,
                "saturated": [bounds.names[k] for k in sat.active], "objective_scale": t,
                "drift_scale": drift}
        return (sat.qdot + scale * motion, {k: scale * a for k, a in alphas.items()},
                time.perf_counter() - t0, info)

    def _active_inequalities(self, problem: TaskProblem, qdot) -> tuple[str, ...]:
        return problem.active_set(qdot, 1e-9) if self.limits else ()
