"""The QP backends of :mod:`qpsolvers`: names, the settings ctrqp gives them, and one solve
with a fallback order.

A backend's answer is only taken after ctrqp checks the point itself (equality residual and
inequality excess within ``feasibility_tol (1 + |rhs|)``); a backend that raises, reports no
solution or returns an inaccurate point hands the problem to the next one of the order.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import qpsolvers
import scipy.sparse as sp

from ctrqp.errors import SolverNotAvailable

__all__ = ["DEFAULT_SETTINGS", "PREFERRED_BACKENDS", "Attempt", "check_backend",
           "default_backend", "known_backends", "solve_qp"]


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
SPARSE = {"osqp", "clarabel", "scs", "qpalm", "piqp", "highs", "ecos", "gurobi", "mosek",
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




def check_backend(name) -> str:
    """``name`` if it is an installed qpsolvers backend; else :class:`SolverNotAvailable`
    saying whether it is unknown or not installed."""
    if not isinstance(name, str):
        raise SolverNotAvailable(f"QP backend must be a name, got {name!r}; installed: "
                                 f"{qpsolvers.available_solvers}")
    if name not in qpsolvers.available_solvers:
        why = "is not installed" if name in known_backends() else "is not a qpsolvers backend"
        raise SolverNotAvailable(f"QP backend {name!r} {why}; installed backends: "
                                 f"{qpsolvers.available_solvers}")
    return name


@dataclass(frozen=True)
class Attempt:
    """One backend's try: its name, status text, and the wall time it took (s)."""

    backend: str
    status: str
    seconds: float


def _excess(x, A, b, G, h, lb, ub) -> float:
    """The largest scaled violation of ``x`` (0 when every row holds)."""
    parts = [np.zeros(1)]
    if A is not None and A.shape[0]:
        parts.append(np.abs(A @ x - b) / (1.0 + np.abs(b)))
    if G is not None and G.shape[0]:
        parts.append((G @ x - h) / (1.0 + np.abs(h)))
    for bound, sign in ((ub, 1.0), (lb, -1.0)):
        if bound is not None:
            k = np.isfinite(bound)
            parts.append(sign * (x[k] - bound[k]) / (1.0 + np.abs(bound[k])))
    return float(max(np.max(p) for p in parts))


def solve_qp(backends: Sequence[str], settings: dict[str, dict], P, q, G, h, A, b, lb, ub,
             feasibility_tol: float) -> tuple[np.ndarray | None, list[Attempt]]:
    """``min 1/2 x^T P x + q^T x`` s.t. ``A x = b``, ``G x <= h``, ``lb <= x <= ub`` with the
    first backend of ``backends`` whose answer passes the feasibility check; ``(x, attempts)``
    with ``x = None`` when none did."""
    attempts: list[Attempt] = []
    n = P.shape[0]
    for name in backends:
        mat = sp.csc_matrix if name in SPARSE else np.asarray
        problem = qpsolvers.Problem(mat(P), q, None if G is None else mat(G), h,
                                    None if A is None else mat(A), b, lb, ub)
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = qpsolvers.solve_problem(problem, solver=name, **settings.get(name, {}))
        except Exception as exc:  # a backend's own error: the next one tries
            attempts.append(Attempt(name, f"raised {type(exc).__name__}: {exc}",
                                    time.perf_counter() - t0))
            continue
        wall = time.perf_counter() - t0
        x = None if sol.x is None else np.asarray(sol.x, dtype=np.float64).reshape(-1)
        if not sol.found or x is None or x.shape != (n,) or not np.all(np.isfinite(x)):
            attempts.append(Attempt(name, f"no solution ({_status(sol)})", wall))
            continue
        excess = _excess(x, A, b, G, h, lb, ub)
        if excess > feasibility_tol:
            attempts.append(Attempt(name, f"inaccurate ({_status(sol)}, violation "
                                          f"{excess:.2g})", wall))
            continue
        attempts.append(Attempt(name, _status(sol), wall))
        return x, attempts
    return None, attempts


def _status(sol) -> str:
    """The backend's status as far as qpsolvers exposes it."""
    extras = getattr(sol, "extras", None) or {}
    status = extras.get("status")
    if status is None:
        status = getattr(extras.get("info"), "status", None)
    return f"status {status}" if status is not None else f"found={sol.found}"
