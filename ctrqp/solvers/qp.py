"""The stack as a quadratic program, solved by any installed ``qpsolvers`` backend.

    min_qdot  1/2 qdot^T W qdot - sum_i alpha_i grad mu_i^T qdot
    s.t.      A qdot = b,   G qdot <= h,   lb <= qdot <= ub

Without inequalities this is exactly eq. GPM_equation. Its KKT conditions are
``W qdot - g + A^T lam = 0`` and ``A qdot = b`` with ``g = sum_i alpha_i grad mu_i``, so
``qdot = W^-1 (g - A^T lam)``; substituting in the rows gives
``lam = (A W^-1 A^T)^-1 (A W^-1 g - b)`` and

    qdot = W^-1 A^T (A W^-1 A^T)^-1 b + (I - W^-1 A^T (A W^-1 A^T)^-1 A) W^-1 g,

the TSGP law: the linear term is ``-alpha grad mu`` itself (not ``W^-1 grad mu``); the
``W^-1`` of eq. GPM_equation comes out of the cost's Hessian ``W``.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import qpsolvers
import scipy.sparse as sp

from ctrqp.errors import NoSolutionFound, SolverNotAvailable
from ctrqp.solvers.base import STEP_CHECK, Solver
from ctrqp.solvers.problem import TaskProblem
from ctrqp.solvers.projection import check_condition, objective_gains, projection
from ctrqp.solvers.registry import register_solver
from ctrqp.solvers.saturation import DEFAULT_MAX_DRIFT, drift_scale
from ctrqp.tasks.base import check_positive

__all__ = ["DEFAULT_SETTINGS", "PREFERRED_BACKENDS", "QP", "default_backend", "known_backends"]

#: Backends in order of preference for ``QP()`` without a name (dense, exact active sets first).
PREFERRED_BACKENDS = ("daqp", "proxqp", "quadprog", "osqp", "clarabel")


def _osqp_settings() -> dict:
    try:
        import osqp

        major = int(str(osqp.__version__).split(".")[0])
    except Exception:  # pragma: no cover - osqp missing or odd version string
        major = 1
    polish = "polishing" if major >= 1 else "polish"
    return {"eps_abs": 1e-9, "eps_rel": 0.0, polish: True, "max_iter": 100_000,
            "eps_prim_inf": 1e-9, "eps_dual_inf": 1e-9}


#: Settings ctrqp passes to each backend (tight tolerances; the defaults of OSQP and
#: ProxQP are ~1e-3 / 1e-5 accurate). Entries given to ``QP(settings=...)`` override them.
DEFAULT_SETTINGS: dict[str, dict] = {
    "osqp": _osqp_settings(),
    "proxqp": {"eps_abs": 1e-10, "eps_rel": 0.0, "max_iter": 10_000},
    "clarabel": {"tol_gap_abs": 1e-13, "tol_gap_rel": 1e-13, "tol_feas": 1e-13,
                 "tol_ktratio": 1e-11, "max_iter": 500},
    "daqp": {},
    "quadprog": {},
    "piqp": {"eps_abs": 1e-10, "eps_rel": 0.0},
    "qpalm": {"eps_abs": 1e-10, "eps_rel": 0.0},
    "highs": {},
    "cvxopt": {"abstol": 1e-12, "reltol": 1e-12, "feastol": 1e-12},
    "scs": {"eps_abs": 1e-10, "eps_rel": 0.0},
}

#: Backends that are given CSC matrices (they warn on, or convert, dense input).
_SPARSE = {"osqp", "clarabel", "scs", "qpalm", "piqp", "highs", "ecos", "gurobi", "mosek",
           "copt", "pdhcg"}


def known_backends() -> list[str]:
    """Every backend name qpsolvers has an interface for, installed or not."""
    import pkgutil

    import qpsolvers.solvers

    names = {m.name[:-1] for m in pkgutil.iter_modules(qpsolvers.solvers.__path__)
             if m.name.endswith("_") and not m.name.startswith("_")}
    return sorted(names | set(qpsolvers.available_solvers))


def default_backend() -> str:
    """The first of :data:`PREFERRED_BACKENDS` installed, else any installed backend."""
    for name in PREFERRED_BACKENDS:
        if name in qpsolvers.available_solvers:
            return name
    if qpsolvers.available_solvers:
        return qpsolvers.available_solvers[0]
    raise SolverNotAvailable("no QP backend is installed (pip install qpsolvers[open_source_"
                             "solvers]); qpsolvers.available_solvers is empty")


@register_solver("qp")
class QP(Solver):
    """Solve the stack as a QP with the ``qpsolvers`` backend ``solver`` (default: the first
    installed of :data:`PREFERRED_BACKENDS`).

    ``settings`` override :data:`DEFAULT_SETTINGS`. After the backend returns, ctrqp checks
    the point itself: equality residual and inequality excess must be within
    ``feasibility_tol (1 + |rhs|)``, otherwise :class:`NoSolutionFound` is raised (as for an
    infeasible problem or a backend failure), carrying the ``qpsolvers.Problem``.
    Inequalities with slack below ``active_tol (1 + |h|)`` are reported in ``active``.
    The objectives' gains are chosen as TSGP chooses them (:meth:`gains`): the adaptive rule,
    then the drift bound ``max_drift`` (m; ``None``: the paper's gains, as
    ``TSGP(limits=False)``); ``step_check`` (m) is the control loop's step check, as for TSGP.
    """

    def __init__(self, solver: str | None = None, *, settings: dict | None = None,
                 feasibility_tol: float = 1e-7, active_tol: float = 1e-8,
                 max_condition: float = 1e10,
                 max_drift: float | None = DEFAULT_MAX_DRIFT,
                 step_check: float | None = STEP_CHECK) -> None:
        if solver is None:
            solver = default_backend()
        if not isinstance(solver, str):
            raise SolverNotAvailable(f"QP backend must be a name, got {solver!r}; installed: "
                                     f"{qpsolvers.available_solvers}")
        if solver not in qpsolvers.available_solvers:
            why = ("is not installed" if solver in known_backends() else
                   "is not a qpsolvers backend")
            raise SolverNotAvailable(
                f"QP backend {solver!r} {why}; installed backends: "
                f"{qpsolvers.available_solvers}")
        self.backend = solver
        self.name = f"qp:{solver}"
        self.settings = dict(DEFAULT_SETTINGS.get(solver, {}))
        if settings:
            self.settings.update(settings)
        self.feasibility_tol = check_positive(feasibility_tol, "feasibility_tol")
        self.active_tol = check_positive(active_tol, "active_tol")
        self.max_condition = check_condition(max_condition, "max_condition")
        self.max_drift = None if max_drift is None else check_positive(max_drift, "max_drift")
        self.step_check = None if step_check is None else check_positive(step_check,
                                                                         "step_check")
        self.sparse = solver in _SPARSE

    @classmethod
    def from_spec(cls, argument: str, **options) -> QP:
        """``qp`` (the default backend) or ``qp:<backend>``."""
        return cls(argument or options.pop("solver", None), **options)

    def __repr__(self) -> str:
        return f"QP({self.backend!r})"

    def qp_problem(self, problem: TaskProblem, alphas: dict[str, float]) -> qpsolvers.Problem:
        """The ``qpsolvers.Problem`` for ``problem`` with the gains ``alphas``."""
        n = problem.n
        g = np.zeros(n)
        for ob in problem.objectives:
            g += alphas[ob.name] * ob.gradient
        mat = sp.csc_matrix if self.sparse else np.asarray
        P = mat(problem.W)
        G = mat(problem.G) if problem.G.shape[0] else None
        h = problem.h.copy() if problem.G.shape[0] else None
        A = mat(problem.A) if problem.A.shape[0] else None
        b = problem.b.copy() if problem.A.shape[0] else None
        return qpsolvers.Problem(P, -g, G, h, A, b, problem.lb, problem.ub)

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

    def _solve(self, problem):
        alphas = self.gains(problem)
        qp = self.qp_problem(problem, alphas)
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = qpsolvers.solve_problem(qp, solver=self.backend, **self.settings)
        except Exception as exc:
            raise NoSolutionFound(f"{self.name}: the backend failed: {type(exc).__name__}: "
                                  f"{exc}", problem=qp) from exc
        wall = time.perf_counter() - t0
        x = sol.x
        if not sol.found or x is None:
            raise NoSolutionFound(
                f"{self.name}: no solution (infeasible QP or backend failure; "
                f"{_status(sol)}); constraints: {list(problem.eq_names)} + "
                f"{list(problem.ineq_names)}", problem=qp)
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        if x.shape != (problem.n,) or not np.all(np.isfinite(x)):
            raise NoSolutionFound(f"{self.name}: the backend returned {x}", problem=qp)
        self._check_feasible(problem, x, qp)
        backend_time = sol.solve_time if sol.solve_time is not None else wall
        info = {"status": _status(sol), "qpsolvers_time": wall, "build_time": sol.build_time,
                "y": sol.y, "z": sol.z, "z_box": sol.z_box}
        return x, alphas, float(backend_time), info

    def _check_feasible(self, problem: TaskProblem, x: np.ndarray, qp) -> None:
        tol = self.feasibility_tol
        if problem.A.shape[0]:
            err = np.abs(problem.A @ x - problem.b)
            bad = np.flatnonzero(err > tol * (1.0 + np.abs(problem.b)))
            if bad.size:
                raise NoSolutionFound(
                    f"{self.name}: inaccurate solution, rows "
                    f"{[problem.eq_names[i] for i in bad]} miss by {err[bad]}", problem=qp)
        excess = problem.violations(x, tol)
        if excess:
            raise NoSolutionFound(
                f"{self.name}: inaccurate or infeasible solution violating {list(excess)}",
                problem=qp)

    def _active_inequalities(self, problem: TaskProblem, qdot: np.ndarray) -> tuple[str, ...]:
        return problem.active_set(qdot, self.active_tol)


def _status(sol) -> str:
    """The backend's status as far as qpsolvers exposes it."""
    extras = getattr(sol, "extras", None) or {}
    status = extras.get("status")
    if status is None:
        status = getattr(extras.get("info"), "status", None)
    return f"status {status}" if status is not None else f"found={sol.found}"
