"""The jet IVP integrated by SciPy's adaptive integrators (RK45, RK23, DOP853).

Same model, segments and jets as the fixed-step core (:mod:`ctrqp.mechanics.core`), with
``scipy.integrate.solve_ivp`` stepping each segment on its normalised parameter. Used by the
finite-difference baseline and the Table 3 benchmark as the analogue of MATLAB's
ode45 / ode23 / ode113, and as a tight-tolerance reference.
"""

from __future__ import annotations

import numpy as np
import scipy.integrate
from numba import njit

from ctrqp.errors import ConvergenceError
from ctrqp.mechanics import core

METHODS = ("RK45", "RK23", "DOP853")


@njit(cache=True)
def _rhs_flat(T, yflat, y, d, g, tp, present, curved, M, R, wk, sp):
    NS = core.state_size(tp.shape[0])
    NC = T.shape[1]
    for r in range(NS):
        for k in range(NC):
            T[y + r, k] = yflat[r * NC + k]
    core.evaluate_rhs(T, y, d, g, tp, present, curved, M, R, wk, sp)
    out = np.empty(NS * NC)
    for r in range(NS):
        for k in range(NC):
            out[r * NC + k] = T[d + r, k]
    return out


def evaluate_adaptive(robot, q, w, yu, S1, R=0, *, method: str = "DOP853",
                      rtol: float = 1e-10, atol: float = 1e-12):
    """Integrate the seeded jets (see :func:`ctrqp.mechanics.core.evaluate`) to the tip with
    ``solve_ivp``.

    Returns ``(Y_tip (NS x NC), b (n+2 x NC), rhs_evaluations)`` like
    :func:`ctrqp.mechanics.core.evaluate`.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    tp = robot.tube_table
    n = robot.n
    NS = core.state_size(n)
    M = S1.shape[1]
    T = core.input_jets(q, w, yu, S1, R)
    NC = T.shape[1]
    lj = 3 * n + 8
    y = lj + 1
    d = y + 2 * NS
    wk = y + 7 * NS
    s_dep, e_dep, present, curved, nominal = core.layout(tp, q)
    core.initial_state(T, y, n, M, R, wk)
    sp = np.zeros((4, M + 1), np.int64)
    state = T[y:y + NS].reshape(-1).copy()
    evals = 0
    for g in range(len(nominal)):
        core.moving_length(T, lj, s_dep[g], -1.0, e_dep[g], 1.0, nominal[g])

        def fun(_, yflat, g=g):
            return _rhs_flat(T, yflat, y, d, g, tp, present, curved, M, R, wk, sp)

        sol = scipy.integrate.solve_ivp(fun, (0.0, 1.0), state, method=method, rtol=rtol,
                                        atol=atol)
        evals += sol.nfev
        if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])):
            raise ConvergenceError(f"solve_ivp ({method}) failed on segment {g}: {sol.message}")
        state = sol.y[:, -1]
    T[y:y + NS] = state.reshape(NS, NC)
    b = core.boundary(T, y, tp, M, R)
    return T[y:y + NS].copy(), b, evals
