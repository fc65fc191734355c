"""Generalised damped least squares, eq. DLS_controller."""

from __future__ import annotations

import time

import numpy as np

from ctrqp.errors import NoSolutionFound
from ctrqp.solvers.base import Solver
from ctrqp.solvers.projection import check_condition
from ctrqp.solvers.registry import register_solver
from ctrqp.tasks.base import check_positive

__all__ = ["DLS"]


@register_solver("dls")
class DLS(Solver):
    """Eq. DLS_controller: ``q-dot = (J^T W_t J + W_D + W_J)^-1 J^T W_t xi_d``, the minimiser
    of ``(J q-dot - xi_d)^T W_t (J q-dot - xi_d) + q-dot^T (W_D + W_J) q-dot``.

    As in Section V: ``W_t = tracking_weight I``, ``W_D = damping I`` and
    ``W_J = joint_weight W(q)`` with ``W`` the stack's weight (the adaptive joint-limit weight
    of :class:`ctrqp.tasks.JointLimits`; identity without a weight task); defaults
    ``damping = joint_weight = 1e-3``, ``tracking_weight = 1``; soft rows weigh
    ``tracking_weight * cost``. With both ``damping`` and
    ``joint_weight`` going to 0 in a fixed ratio the answer tends to RR with the weight
    ``damping I + joint_weight W``. Objectives are ignored (``alpha = 0``), inequalities
    reported in ``violated``. Raises :class:`NoSolutionFound` when the matrix to invert has a
    condition number above ``max_condition`` (e.g. no damping and a redundant robot). Like
    RR, a baseline without step check unless ``step_check`` (m) is given.
    """

    name = "dls"
    soft_rows = True

    def __init__(self, *, damping: float = 1e-3, joint_weight: float = 1e-3,
                 tracking_weight: float = 1.0, step_check: float | None = None,
                 max_condition: float = 1e14) -> None:
        self.step_check = None if step_check is None else check_positive(step_check,
                                                                         "step_check")
        self.damping = check_positive(damping, "damping", allow_zero=True)
        self.joint_weight = check_positive(joint_weight, "joint_weight", allow_zero=True)
        self.tracking_weight = check_positive(tracking_weight, "tracking_weight")
        self.max_condition = check_condition(max_condition, "max_condition")

    def __repr__(self) -> str:
        return (f"DLS(damping={self.damping}, joint_weight={self.joint_weight}, "
                f"tracking_weight={self.tracking_weight})")

    def _solve(self, problem):
        t0 = time.perf_counter()
        A, b, n = problem.A, problem.b, problem.n
        # W_t: tracking_weight on hard rows, tracking_weight * cost on soft ones
        cost = problem.row_cost if problem.row_cost is not None else np.zeros(len(b))
        wt = self.tracking_weight * np.where(cost > 0.0, cost, 1.0)
        H = (A.T @ (wt[:, None] * A) + self.damping * np.eye(n)
             + self.joint_weight * problem.W)
        cond = float(np.linalg.cond(H))
        if not cond <= self.max_condition:
            raise NoSolutionFound(
                f"DLS: J^T W_t J + W_D + W_J is singular (condition number {cond:.3g} > "
                f"{self.max_condition:.3g}); increase the damping", problem=problem.as_dict())
        qdot = np.linalg.solve(H, A.T @ (wt * b))
        elapsed = time.perf_counter() - t0
        alphas = {ob.name: 0.0 for ob in problem.objectives}
        return qdot, alphas, elapsed, {"condition": cond}
