"""The backend layer (ctrqp.solvers.backends): the null-space form given to OSQP against the
full problem solved by an active-set backend, on random problems and on a benchmark problem
where OSQP on the full form stalls."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import qpsolvers
import scipy.sparse as sp

from ctrqp.solvers.backends import DEFAULT_SETTINGS, eliminated, polish, solve_qp

DATA = Path(__file__).resolve().parent / "data"

pytestmark = pytest.mark.skipif("daqp" not in qpsolvers.available_solvers,
                                reason="the reference needs daqp")


def _random_problem(rng, n=6, m=3, k=5):
    L = rng.normal(size=(n, n))
    P = L @ L.T + np.diag(10.0 ** rng.uniform(0, 5, n))  # condition up to ~1e5
    x_feasible = rng.normal(size=n)
    A = rng.normal(size=(m, n))
    G = rng.normal(size=(k, n))
    return (P, rng.normal(size=n), G, G @ x_feasible + rng.uniform(0, 0.1, k), A,
            A @ x_feasible, x_feasible - 1.0, x_feasible + 1.0)


def test_eliminated_problem_has_the_same_optimum():
    rng = np.random.default_rng(3)
    for _ in range(20):
        P, q, G, h, A, b, lb, ub = _random_problem(rng)
        x_ref, _ = solve_qp(["daqp"], DEFAULT_SETTINGS, P, q, G, h, A, b, lb, ub, 1e-9)
        (Pz, qz, Gz, hz), x0, N = eliminated(P, q, G, h, A, b, lb, ub)
        np.testing.assert_allclose(A @ N, 0.0, atol=1e-12)
        np.testing.assert_allclose(A @ x0, b, atol=1e-12)
        z = qpsolvers.solve_qp(Pz, qz, Gz, hz, solver="daqp")
        np.testing.assert_allclose(x0 + N @ z, x_ref, rtol=1e-8, atol=1e-10)


def _stored(name: str) -> tuple[list[np.ndarray], np.ndarray]:
    """The QP stored as ``tests/data/<name>.npz`` (``P, q, G, h, A, b, lb, ub``) and daqp's
    answer to it."""
    data = np.load(DATA / f"{name}.npz")
    args = [data[k] for k in ("P", "q", "G", "h", "A", "b", "lb", "ub")]
    x_ref, _ = solve_qp(["daqp"], DEFAULT_SETTINGS, *args, 1e-9)
    return args, x_ref


def test_osqp_on_a_thin_feasible_set():
    """A problem of ``ctrqp bench qp`` (seed 0, the third): tip rows, joint-limit weights up to
    5e5, a velocity bound and an obstacle row active at the optimum. OSQP on the full form
    stops at its iteration limit at any tolerance; on the null-space form it agrees with
    the active-set answer."""
    if "osqp" not in qpsolvers.available_solvers:
        pytest.skip("osqp not installed")
    args, x_ref = _stored("osqp_stall")
    x, attempts = solve_qp(["osqp"], DEFAULT_SETTINGS, *args, 1e-9)
    assert x is not None, attempts
    np.testing.assert_allclose(x, x_ref, rtol=1e-8, atol=1e-9)
    P, q, G, h, A, b, lb, ub = args
    full = qpsolvers.Problem(sp.csc_matrix(P), q, sp.csc_matrix(G), h, sp.csc_matrix(A), b,
                             lb, ub)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # OSQP's own status warning
        assert not qpsolvers.solve_problem(full, solver="osqp",
                                           **DEFAULT_SETTINGS["osqp"]).found


def test_equalities_that_fix_the_point():
    """Full-rank equality rows leave nothing to optimise: the point itself, checked."""
    if "osqp" not in qpsolvers.available_solvers:
        pytest.skip("osqp not installed")
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 4))
    b = rng.normal(size=4)
    x, _ = solve_qp(["osqp"], DEFAULT_SETTINGS, np.eye(4), np.zeros(4), None, None, A, b,
                    None, None, 1e-9)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10)
    inconsistent = np.vstack([A, A[:1]]), np.r_[b, b[0] + 1.0]
    x, attempts = solve_qp(["osqp"], DEFAULT_SETTINGS, np.eye(4), np.zeros(4), None, None,
                           *inconsistent, None, None, 1e-9)
    assert x is None and attempts[-1].backend == "osqp"


def test_proxqp_on_a_problem_it_called_infeasible():
    """A problem of ``ctrqp bench qp`` (seed 1, the 45th) that ProxQP, through qpsolvers with
    its default infeasibility tolerance, declares primal infeasible although an elastic LP
    (and every other backend) solves it; called directly with ``eps_primal_inf = 1e-8`` it
    agrees with the active-set answer."""
    if "proxqp" not in qpsolvers.available_solvers:
        pytest.skip("proxqp not installed")
    args, x_ref = _stored("proxqp_false_infeasible")
    x, attempts = solve_qp(["proxqp"], DEFAULT_SETTINGS, *args, 1e-9)
    assert x is not None and attempts[0].backend == "proxqp", attempts
    np.testing.assert_allclose(x, x_ref, rtol=1e-7, atol=1e-9)
    default = {k: v for k, v in DEFAULT_SETTINGS["proxqp"].items() if "_inf" not in k}
    assert not qpsolvers.solve_problem(qpsolvers.Problem(*args), solver="proxqp",
                                       **default).found  # the reason for the direct call


@pytest.mark.parametrize("seed", range(6))
def test_polish_turns_a_rough_answer_into_the_exact_optimum(seed):
    """A point 1e-7 off the optimum (daqp's, to round-off) reveals the active set; polishing
    solves its KKT system and returns the optimum itself. From any other point it returns the
    optimum or the point as it was, never another point."""
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng)
    exact = qpsolvers.solve_qp(*problem, solver="daqp")
    assert exact is not None
    tol = 1e-9 * (1.0 + np.abs(exact).max())
    x, polished = polish(*problem, exact + 1e-7 * rng.normal(size=exact.shape))
    assert polished
    np.testing.assert_allclose(x, exact, atol=tol)
    outcomes = set()
    for _ in range(20):
        start = exact + rng.normal(scale=0.3, size=exact.shape)
        x, polished = polish(*problem, start)
        outcomes.add(polished)
        if polished:
            np.testing.assert_allclose(x, exact, atol=tol)
        else:
            np.testing.assert_array_equal(x, start)
    assert False in outcomes  # some starts reveal a wrong active set
