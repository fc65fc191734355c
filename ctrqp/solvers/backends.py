"""The QP backends of :mod:`qpsolvers`: names, the settings ctrqp gives them, and one solve
with a fallback order.

A backend's answer is polished on the active set it reveals (:func:`polish`) and taken only
after ctrqp checks the point itself (equality residual and inequality excess within
``feasibility_tol (1 + |rhs|)``); a backend that raises, reports no solution or returns an
inaccurate point hands the problem to the next one of the order.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import qpsolvers
import scipy.sparse as sp
from numba import njit

from ctrqp.errors import SolverNotAvailable

__all__ = ["DEFAULT_SETTINGS", "ELIMINATE", "PREFERRED_BACKENDS", "Attempt", "check_backend",
           "default_backend", "eliminated", "known_backends", "polish", "solve_qp"]


#: Backends in order of preference for ``QP()`` without a name (dense, exact active sets first).
PREFERRED_BACKENDS = ("daqp", "proxqp", "quadprog", "osqp", "clarabel")


#: Settings ctrqp passes to each backend (tight tolerances; the defaults of OSQP and
#: ProxQP are ~1e-3 / 1e-5 accurate; OSQP's own polishing stays off: :func:`polish` does it
#: for every backend, and OSQP prints a line on stdout whenever no row is active). Entries
#: given to ``QP(settings=...)`` override them.
DEFAULT_SETTINGS: dict[str, dict] = {
    "osqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 100_000, "eps_prim_inf": 1e-9,
             "eps_dual_inf": 1e-9},
    "proxqp": {"eps_abs": 1e-10, "eps_rel": 0.0, "max_iter": 10_000, "eps_primal_inf": 1e-8,
               "eps_dual_inf": 1e-8},
    "clarabel": {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11,
                 "tol_ktratio": 1e-9, "max_iter": 500},
    "daqp": {"primal_tol": 1e-10},
    "quadprog": {},
    "piqp": {"eps_abs": 1e-10, "eps_rel": 0.0},
    "qpalm": {"eps_abs": 1e-10, "eps_rel": 0.0},
    "highs": {},
    "cvxopt": {"abstol": 1e-12, "reltol": 1e-12, "feastol": 1e-12},
    "scs": {"eps_abs": 1e-10, "eps_rel": 0.0},
}

#: Backends given only the problem in the null space of its equality rows
#: (:func:`eliminated`): OSQP's ADMM stalls at its iteration limit, at any tolerance, when the
#: equality rows and the active bounds leave a thin feasible set (measured on ``ctrqp bench
#: qp``); on the reduced problem it converges in a few iterations. The other backends try the
#: full problem first and the reduced one when that fails (Clarabel's interior point stops
#: with InsufficientProgress on some such sets, and solves them reduced).
ELIMINATE = {"osqp"}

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


POLISH_TOLERANCES = (1e-9, 1e-7, 1e-5, 1e-3)
"""Scaled slacks below which :func:`polish` treats an inequality as active, tried in turn."""


def _all_rows(G, h, lb, ub, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Inequalities and finite bounds as rows ``C x <= d``."""
    C, d = [np.zeros((0, n))], [np.zeros(0)]
    if G is not None:
        C.append(np.asarray(G.todense() if sp.issparse(G) else G))
        d.append(h)
    eye = np.eye(n)
    for bound, sign in ((ub, 1.0), (lb, -1.0)):
        if bound is not None:
            k = np.flatnonzero(np.isfinite(bound))
            C.append(sign * eye[k])
            d.append(sign * bound[k])
    return np.vstack(C), np.concatenate(d)


def polish(P, q, G, h, A, b, lb, ub, x: np.ndarray) -> tuple[np.ndarray, bool]:
    """The exact optimum on the active set that ``x`` (an approximate solution) reveals.

    For each tolerance of :data:`POLISH_TOLERANCES` in turn, the inequalities with slack below
    it ``(1 + |d|)`` are taken as equalities and the KKT system solved directly; the first
    polished point that keeps every other row, satisfies the stationarity condition and has
    every multiplier of an active inequality >= 0 (so it is the optimum) is returned, else
    ``x``; with whether it was polished. Iterative backends (ADMM, interior points) stop at
    1e-4 .. 1e-9: this brings their answers to the exact active-set solution.
    """
    n = x.shape[0]
    C, d = _all_rows(G, h, lb, ub, n)
    Aeq = np.zeros((0, n)) if A is None else np.asarray(A.todense() if sp.issparse(A) else A)
    beq = np.zeros(0) if b is None else b
    Pd = np.asarray(P.todense() if sp.issparse(P) else P)
    slack = (d - C @ x) / (1.0 + np.abs(d))
    tried: set[bytes] = set()
    for tol in POLISH_TOLERANCES:
        active = np.flatnonzero(slack <= tol)
        if active.tobytes() in tried:
            continue
        tried.add(active.tobytes())
        xp = _kkt(Pd, q, Aeq, beq, C, d, active)
        if xp is not None:
            return xp, True
    return x, False


def _kkt(P, q, Aeq, beq, C, d, active) -> np.ndarray | None:
    """The equality-constrained optimum with ``C[active] x = d[active]``, if it is the
    optimum of the whole problem (feasible, stationary, multipliers >= 0)."""
    xp, optimal = _kkt_point(P, np.ascontiguousarray(q, dtype=np.float64), Aeq,
                             np.ascontiguousarray(beq, dtype=np.float64), C, d, active)
    return xp if optimal else None


@njit(cache=True)
def _kkt_point(P, q, Aeq, beq, C, d, active):
    """``(x, optimal)`` of :func:`_kkt`: the least-squares solution of the KKT system (the
    rank cut at machine precision, as NumPy's ``lstsq``) and whether it keeps the other rows,
    meets the active ones, is stationary and has multipliers >= 0."""
    n, me, ma = P.shape[0], Aeq.shape[0], len(active)
    m = me + ma
    M = np.empty((m, n))
    M[:me] = Aeq
    rhs = np.empty(n + m)
    rhs[:n] = -q
    rhs[n:n + me] = beq
    for i in range(ma):
        M[me + i] = C[active[i]]
        rhs[n + me + i] = d[active[i]]
    K = np.zeros((n + m, n + m))
    K[:n, :n] = P
    K[:n, n:] = M.T
    K[n:, :n] = M
    sol = np.linalg.lstsq(K, rhs, rcond=np.finfo(np.float64).eps * (n + m))[0]
    xp = sol[:n].copy()
    is_active = np.zeros(len(d), dtype=np.bool_)
    is_active[active] = True
    for r in range(len(d)):  # keeps every other row
        if not is_active[r] and not C[r] @ xp <= d[r] + 1e-10 * (1.0 + abs(d[r])):
            return xp, False
    for r in range(m):  # meets the active ones (NumPy's allclose, rtol 1e-9, atol 1e-13)
        if not abs(M[r] @ xp - rhs[n + r]) <= 1e-13 + 1e-9 * abs(rhs[n + r]):
            return xp, False
    Px = P @ xp
    residual = Px + q + M.T @ sol[n:] if m else Px + q
    if not np.linalg.norm(residual) <= 1e-8 * (1.0 + np.linalg.norm(q) + np.linalg.norm(Px)):
        return xp, False
    mult = sol[n + me:]
    largest = np.abs(mult).max() if ma else 0.0
    return xp, bool(np.all(mult >= -1e-8 * (1.0 + largest)))


def eliminated(P, q, G, h, A, b, lb, ub) -> tuple[tuple, np.ndarray, np.ndarray]:
    """The QP in the null space of its equality rows: with ``x = x0 + N z`` (``x0`` the
    minimum-norm solution of ``A x = b``, ``N`` an orthonormal basis of ``ker A``, rank by
    the SVD at ``max(shape) eps s_max``), ``min 1/2 z^T (N^T P N) z + (N^T (P x0 + q))^T z``
    s.t. ``C N z <= d - C x0`` with the inequalities and bounds as rows ``C x <= d``.
    Returns ``((Pz, qz, Gz, hz), x0, N)``; inconsistent equality rows leave ``x0`` off
    ``A x = b``, which the feasibility check of the answer then refuses."""
    Ad = np.asarray(A.todense() if sp.issparse(A) else A)
    U, S, Vt = np.linalg.svd(Ad)
    rank = int(np.count_nonzero(S > max(Ad.shape) * np.finfo(float).eps * S.max(initial=0.0)))
    x0 = Vt[:rank].T @ ((U[:, :rank].T @ b) / S[:rank])
    N = Vt[rank:].T
    Pd = np.asarray(P.todense() if sp.issparse(P) else P)
    C, d = _all_rows(G, h, lb, ub, Pd.shape[0])
    reduced = (N.T @ Pd @ N, N.T @ (Pd @ x0 + q), C @ N, d - C @ x0)
    return reduced, x0, N


def _proxqp(settings: dict, P, q, G, h, A, b, lb, ub) -> qpsolvers.Solution:
    """ProxQP's dense solver called directly: ``settings`` are attributes of its settings
    object. qpsolvers does not pass the infeasibility tolerances ``eps_primal_inf`` /
    ``eps_dual_inf``, and at ProxQP's default (1e-4) it declared 2 of 195 feasible problems
    of ``ctrqp bench qp --seed 1`` primal infeasible."""
    import proxsuite

    n = P.shape[0]
    C, d = _all_rows(G, h, lb, ub, n)
    Aeq = None if A is None or A.shape[0] == 0 else np.asarray(A)
    solver = proxsuite.proxqp.dense.QP(n, 0 if Aeq is None else Aeq.shape[0], C.shape[0])
    for key, value in settings.items():
        setattr(solver.settings, key, value)
    solver.init(np.asarray(P), q, Aeq, None if Aeq is None else b,
                C if C.shape[0] else None, np.full(d.shape, -np.inf) if d.size else None,
                d if d.size else None)
    solver.solve()
    status = solver.results.info.status
    found = status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    return qpsolvers.Solution(qpsolvers.Problem(P, q), found=found,
                              x=solver.results.x.copy(), extras={"status": status})


def _backend(name: str, settings: dict, reduce: bool, P, q, G, h, A, b, lb, ub):
    """One backend call: qpsolvers' solution and its ``x`` in the original variables; with
    ``reduce`` on the problem in the null space of the equality rows (:func:`eliminated`)."""
    if reduce:
        (P, q, G, h), x0, N = eliminated(P, q, G, h, A, b, lb, ub)
        A = b = lb = ub = None
        if G.shape[0] == 0:
            G = h = None
        if N.shape[1] == 0:  # the equality rows fix x: nothing left to optimise
            return qpsolvers.Solution(qpsolvers.Problem(P, q), found=True, x=x0), x0
    if name == "proxqp":
        sol = _proxqp(settings, P, q, G, h, A, b, lb, ub)
    else:
        mat = sp.csc_matrix if name in SPARSE else np.asarray
        problem = qpsolvers.Problem(mat(P), q, None if G is None else mat(G), h,
                                    None if A is None else mat(A), b, lb, ub)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = qpsolvers.solve_problem(problem, solver=name, **settings)
    if sol.x is None or not reduce:
        return sol, sol.x
    return sol, x0 + N @ np.asarray(sol.x, dtype=np.float64).reshape(-1)


def _forms(name: str, A) -> tuple[bool, ...]:
    """The forms a backend is tried on, in order (``True``: the null-space form): backends of
    :data:`ELIMINATE` only on it, the others on the full problem, then on it."""
    if A is None or A.shape[0] == 0:
        return (False,)
    return (True,) if name in ELIMINATE else (False, True)


def _attempt(name: str, settings: dict, reduce: bool, problem: tuple,
             feasibility_tol: float) -> tuple[np.ndarray | None, Attempt]:
    """One try of a backend: its polished, checked answer (or ``None``) and the record."""
    P, q, G, h, A, b, lb, ub = problem
    label = f"{name} (null space)" if reduce and name not in ELIMINATE else name
    t0 = time.perf_counter()
    try:
        sol, x = _backend(name, settings, reduce, *problem)
    except Exception as exc:  # a backend's own error: the next one tries
        return None, Attempt(label, f"raised {type(exc).__name__}: {exc}",
                             time.perf_counter() - t0)
    wall = time.perf_counter() - t0
    x = None if x is None else np.asarray(x, dtype=np.float64).reshape(-1)
    if x is None or x.shape != (P.shape[0],) or not np.all(np.isfinite(x)):
        return None, Attempt(label, f"no solution ({_status(sol)})", wall)
    x, polished = polish(P, q, G, h, A, b, lb, ub, x)
    if not sol.found and not polished:  # an "almost solved" answer counts once polished
        return None, Attempt(label, f"no solution ({_status(sol)})", wall)
    excess = _excess(x, A, b, G, h, lb, ub)
    if excess > feasibility_tol:
        return None, Attempt(label, f"inaccurate ({_status(sol)}, violation {excess:.2g})",
                             wall)
    return x, Attempt(label, _status(sol), wall)


def solve_qp(backends: Sequence[str], settings: dict[str, dict], P, q, G, h, A, b, lb, ub,
             feasibility_tol: float) -> tuple[np.ndarray | None, list[Attempt]]:
    """``min 1/2 x^T P x + q^T x`` s.t. ``A x = b``, ``G x <= h``, ``lb <= x <= ub`` with the
    first backend of ``backends`` (on each of its :func:`_forms`) whose answer passes the
    feasibility check; ``(x, attempts)`` with ``x = None`` when none did."""
    attempts: list[Attempt] = []
    problem = (P, q, G, h, A, b, lb, ub)
    for name in backends:
        for reduce in _forms(name, A):
            x, attempt = _attempt(name, settings.get(name, {}), reduce, problem,
                                  feasibility_tol)
            attempts.append(attempt)
            if x is not None:
                return x, attempts
    return None, attempts


def _status(sol) -> str:
    """The backend's status as far as qpsolvers exposes it."""
    extras = getattr(sol, "extras", None) or {}
    status = extras.get("status")
    if status is None:
        status = getattr(extras.get("info"), "status", None)
    return f"status {status}" if status is not None else f"found={sol.found}"
