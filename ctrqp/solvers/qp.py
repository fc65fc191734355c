"""The stack as a quadratic program, solved by ``qpsolvers`` backends
(:mod:`ctrqp.solvers.backends`).

    min_qdot  1/2 qdot^T W qdot - sum_i alpha_i grad mu_i^T qdot
    s.t.      A qdot = b,   G qdot <= h,   lb <= qdot <= ub

Without inequalities this is exactly eq. GPM_equation. Its KKT conditions are
``W qdot - g + A^T lam = 0`` and ``A qdot = b`` with ``g = sum_i alpha_i grad mu_i``, so
``qdot = W^-1 (g - A^T lam)``; substituting in the rows gives
``lam = (A W^-1 A^T)^-1 (A W^-1 g - b)`` and

    qdot = W^-1 A^T (A W^-1 A^T)^-1 b + (I - W^-1 A^T (A W^-1 A^T)^-1 A) W^-1 g,

the TSGP law: the linear term is ``-alpha grad mu`` itself (not ``W^-1 grad mu``); the
``W^-1`` of eq. GPM_equation comes out of the cost's Hessian ``W``.

With soft rows or several priority levels the QP is resolved lexicographically
(:mod:`ctrqp.solvers.hierarchy`); with hard rows of one level it is exactly the problem above.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ctrqp.errors import NoSolutionFound, SolverNotAvailable
from ctrqp.solvers.backends import (
    DEFAULT_SETTINGS,
    PREFERRED_BACKENDS,
    Attempt,
    check_backend,
    default_backend,
    solve_qp,
)
from ctrqp.solvers.base import STEP_CHECK, Solver
from ctrqp.solvers.diagnose import conflict
from ctrqp.solvers.hierarchy import lexicographic
from ctrqp.solvers.problem import TaskProblem
from ctrqp.solvers.projection import check_condition, objective_gains, projection
from ctrqp.solvers.registry import register_solver
from ctrqp.solvers.saturation import DEFAULT_MAX_DRIFT, drift_scale
from ctrqp.tasks.base import check_positive

__all__ = ["DEFAULT_SETTINGS", "PREFERRED_BACKENDS", "QP", "default_backend"]


@register_solver("qp")
class QP(Solver):
    """Solve the stack as a QP with the ``qpsolvers`` backend ``solver`` (default: the first
    installed of :data:`PREFERRED_BACKENDS`), or with a fallback order of backends
    (``QP(["osqp", "daqp"])``: the next is asked when one fails).

    ``settings`` (``{backend: {...}}``, or one dict for a single backend) override
    :data:`DEFAULT_SETTINGS`. A backend's answer is taken only when its equality residual and
    inequality excess are within ``feasibility_tol (1 + |rhs|)``. When no backend finds one,
    :class:`NoSolutionFound` names the rows and bounds that conflict (an elastic LP,
    :mod:`ctrqp.solvers.diagnose`) and carries the problem. Inequalities with slack below
    ``active_tol (1 + |h|)`` are reported in ``active``. The objectives' gains are chosen as
    TSGP chooses them (:meth:`gains`): the adaptive rule, then the drift bound ``max_drift``
    (m; ``None``: the paper's gains, as ``TSGP(limits=False)``); ``step_check`` (m) is the
    control loop's step check, as for TSGP. Soft rows and priority levels are honoured
    (:mod:`ctrqp.solvers.hierarchy`).
    """

    soft_rows = True
    priorities = True

    def __init__(self, solver: str | Sequence[str] | None = None, *,
                 settings: dict | None = None, feasibility_tol: float = 1e-7,
                 active_tol: float = 1e-8, max_condition: float = 1e10,
                 max_drift: float | None = DEFAULT_MAX_DRIFT,
                 step_check: float | None = STEP_CHECK) -> None:
        if solver is None:
            names = [default_backend()]
        elif isinstance(solver, str) or not isinstance(solver, Sequence):
            names = [solver]  # check_backend names a wrong type
        else:
            names = list(solver)
        if not names:
            raise SolverNotAvailable("QP needs at least one backend")
        self.backends = [check_backend(b) for b in names]
        self.backend = self.backends[0]
        self.name = "qp:" + "+".join(self.backends)
        self.settings = {b: dict(DEFAULT_SETTINGS.get(b, {})) for b in self.backends}
        if settings:
            per_backend = all(k in self.backends for k in settings)
            for b in self.backends if not per_backend else settings:
                self.settings[b].update(settings[b] if per_backend else settings)
        self.feasibility_tol = check_positive(feasibility_tol, "feasibility_tol")
        self.active_tol = check_positive(active_tol, "active_tol")
        self.max_condition = check_condition(max_condition, "max_condition")
        self.max_drift = None if max_drift is None else check_positive(max_drift, "max_drift")
        self.step_check = None if step_check is None else check_positive(step_check,
                                                                         "step_check")

    @classmethod
    def from_spec(cls, argument: str, **options) -> QP:
        """``qp`` (the default backend), ``qp:<backend>`` or ``qp:<b1>+<b2>`` (fallback)."""
        names = argument.split("+") if argument else options.pop("solver", None)
        return cls(names, **options)

    def __repr__(self) -> str:
        return f"QP({self.backends!r})"

    def gains(self, problem: TaskProblem) -> dict[str, float]:
        """The objectives' gains: the adaptive rule where asked, then the drift bound of
        :func:`~ctrqp.solvers.saturation.drift_scale` on the unconstrained (TSGP) motion, as
        :class:`~ctrqp.solvers.TSGP` applies it, so that the two agree when no inequality is
        active."""
        if not problem.objectives:
            return {}
        if self.max_drift is None and all(ob.adaptive is None for ob in problem.objectives):
            return objective_gains(problem, None)[0]
        proj = projection(problem, self.max_condition, what=self.name, robust=True)
        alphas, nulls = objective_gains(problem, proj)
        if self.max_drift is None:
            return alphas
        motion = sum((alphas[k] * v for k, v in nulls.items()), start=0.0 * proj.primary)
        drift = drift_scale(problem, proj.primary, motion, self.max_drift)
        return {k: drift * a for k, a in alphas.items()}

    def _solve(self, problem: TaskProblem):
        alphas = self.gains(problem)
        g = np.zeros(problem.n)
        for ob in problem.objectives:
            g += alphas[ob.name] * ob.gradient
        attempts: list[Attempt] = []

        def solve(P, q, A, b) -> np.ndarray:
            x, tries = solve_qp(self.backends, self.settings, P, q,
                                problem.G if problem.G.shape[0] else None,
                                problem.h if problem.G.shape[0] else None,
                                A if A.shape[0] else None, b if A.shape[0] else None,
                                problem.lb, problem.ub, self.feasibility_tol)
            attempts.extend(tries)
            if x is None:
                raise self._failure(problem, A, b, tries)
            return x

        if problem.plain:
            x = solve(problem.W, -g, problem.A, problem.b)
        else:
            x = lexicographic(problem, g, solve)
        info = {"status": attempts[-1].status, "backend": attempts[-1].backend,
                "attempts": [(a.backend, a.status) for a in attempts]}
        return x, alphas, float(sum(a.seconds for a in attempts)), info

    def _failure(self, problem: TaskProblem, A: np.ndarray, b: np.ndarray,
                 tries: list[Attempt]) -> NoSolutionFound:
        """:class:`NoSolutionFound` with what each backend said and the conflict."""
        names = tuple(problem.eq_names) if A.shape[0] == problem.A.shape[0] else tuple(
            f"row{k}" for k in range(A.shape[0]))
        why = conflict(problem, (A, b, names))
        said = "; ".join(f"{t.backend}: {t.status}" for t in tries)
        return NoSolutionFound(f"{self.name}: no solution ({said}); {why}",
                               problem=problem.as_dict())

    def _active_inequalities(self, problem: TaskProblem, qdot: np.ndarray) -> tuple[str, ...]:
        return problem.active_set(qdot, self.active_tol)
