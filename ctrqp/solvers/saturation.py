"""Limit-safe closed forms: saturation in the null space with task scaling (SNS).

Flacco, De Luca, Khatib, "Control of redundant robots under hard joint constraints:
saturation in the null space", IEEE T-RO 31(3), 2015, Algorithm 1, generalised from boxes on
``q-dot`` to any rows ``C q-dot <= d``: the joint space of a CTR over one step is a box in the
coordinates ``(alpha, gamma)`` (:class:`ctrqp.description.JointSpace`), i.e. rows in
``q-dot``, and velocity limits and the tasks' inequalities are rows too.

**Primary level** (RR and TSGP): the W-weighted minimum-norm solution of the equality rows
``A q-dot = s b`` (eq. primary_task) with the saturated rows ``C_S q-dot = d_S`` stacked below
them is affine in the task scale ``s``: ``q-dot(s) = u + s v``. Starting with no saturated row
and ``s = 1``: if every row holds, done; otherwise the row that limits the scale the most is
saturated (held at its bound, its motion taken over by the other joints in the null space of
the rest) and the solution recomputed. When no further row can be saturated (the stacked rows
lose rank: the task cannot be met within the bounds) the best scaled solution found is kept:
the task is scaled down, never its direction changed. ``q-dot = 0`` always satisfies the
joint-space rows, so the result always exists.

**Objective level** (TSGP): the gradient motion ``N W^-1 sum_i alpha_i grad mu_i``
(eq. GPM_equation) in the null space of the final stacked rows, scaled by the largest factor
``t`` in ``[0, 1]`` that keeps every row, and by the drift bound of :func:`drift_scale`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ctrqp.solvers.problem import TaskProblem

__all__ = ["DEFAULT_MAX_DRIFT", "Rows", "Saturated", "drift_scale", "objective_scale", "rows",
           "saturate"]

DEFAULT_MAX_DRIFT = 1e-5
"""Bound (m) on the predicted second-order drift of the tracked rows that the objective's
null-space motion causes in one step (:func:`drift_scale`): a tenth of a 0.1 mm tracking
tolerance."""

TOLERANCE = 1e-12
"""Slack (in the rows' units, relative to ``1 + |d|``) below which a row counts as held."""


@dataclass(frozen=True)
class Rows:
    """Inequality rows ``C q-dot <= d`` with their names."""

    C: np.ndarray
    d: np.ndarray
    names: tuple[str, ...]


def rows(problem: TaskProblem) -> Rows:
    """Every inequality the problem carries as rows: the stack's ``G q-dot <= h``, its finite
    bounds ``lb`` / ``ub``, and the robot's joint space over the step."""
    n = problem.n
    C, d, names = [problem.G], [problem.h], list(problem.ineq_names)
    eye = np.eye(n)
    for bound, sign, bnames in ((problem.ub, 1.0, problem.ub_names),
                                (problem.lb, -1.0, problem.lb_names)):
        if bound is None:
            continue
        finite = np.flatnonzero(np.isfinite(bound))
        C.append(sign * eye[finite])
        d.append(sign * bound[finite])
        names += [bnames[k] for k in finite]
    if problem.joint_rows is not None:
        G, h, jnames = problem.joint_rows
        C.append(G)
        d.append(h)
        names += list(jnames)
    return Rows(np.vstack(C), np.concatenate(d), tuple(names))


@njit(cache=True)
def _pinv(Winv: np.ndarray, M: np.ndarray, rcond: float) -> tuple[np.ndarray, int]:
    """``W^-1 M^T (M W^-1 M^T)^+`` with eigenvalues below ``rcond`` times the largest
    dropped, and the rank kept."""
    if M.shape[0] == 0:
        return np.zeros((Winv.shape[0], 0)), 0
    WM = Winv @ M.T
    K = M @ WM
    ev, V = np.linalg.eigh(0.5 * (K + K.T))
    keep = ev > rcond * max(ev[-1], 0.0)
    rank = int(np.count_nonzero(keep))
    if rank == 0:
        return np.zeros_like(WM), 0
    Vk = V[:, keep]
    return (WM @ (Vk / ev[keep])) @ Vk.T, rank


@dataclass(frozen=True)
class Saturated:
    """The primary level's answer: ``qdot``, the task ``scale`` (1 when met), the saturated
    rows ``active`` (indices into the :class:`Rows`) and the pseudo-inverse ``pinv`` of the
    stacked rows ``M`` (task rows, then the saturated ones), for the null space."""

    qdot: np.ndarray
    scale: float
    active: tuple[int, ...]
    pinv: np.ndarray
    M: np.ndarray

    def null(self, x: np.ndarray) -> np.ndarray:
        """``(I - pinv M) x``: ``x`` in the null space of the stacked rows."""
        return x - self.pinv @ (self.M @ x) if self.M.shape[0] else x


@njit(cache=True)
def _scale_interval(C: np.ndarray, d: np.ndarray, u: np.ndarray, v: np.ndarray
                    ) -> tuple[float, float]:
    """``[lo, hi]`` of the scales ``s`` in ``[0, 1]`` with ``C (u + s v) <= d`` (empty when
    ``lo > hi``)."""
    lo, hi = 0.0, 1.0
    room = d - C @ u + TOLERANCE * (1.0 + np.abs(d))
    rate = C @ v
    for k in range(len(d)):
        if rate[k] > 0.0:
            hi = min(hi, room[k] / rate[k])
        elif rate[k] < 0.0:
            lo = max(lo, room[k] / rate[k])
        elif room[k] < 0.0:
            return 1.0, 0.0
    return lo, hi


@njit(cache=True)
def _primary(A, b, C, d, Winv, rcond):
    """The primary level on arrays: ``(qdot, scale, active rows, pinv, M)`` of the best
    scaled solution; ``(0, -1, no row, n x 0, 0 x n)`` when even the zero task violates a
    row."""
    n, r, m = A.shape[1], len(d), A.shape[0]
    order = np.empty(r, dtype=np.int64)  # the saturated rows, in the order they were taken
    taken = 0
    base_rank = -1
    is_free = np.ones(r, dtype=np.bool_)
    best = (np.zeros(n), -1.0, order[:0].copy(), np.zeros((n, 0)), np.zeros((0, n)))
    scaled = 1.0 + np.abs(d)
    for _ in range(r + 1):
        active = order[:taken]
        M = np.empty((m + taken, n))
        M[:m] = A
        M[m:] = C[active]
        pinv, rank = _pinv(Winv, M, rcond)
        if base_rank < 0:
            base_rank = rank
        elif rank < base_rank + taken:  # the new row depends on the others: stop
            break
        rhs_u = np.zeros(m + taken)
        rhs_u[m:] = d[active]
        rhs_v = np.zeros(m + taken)
        rhs_v[:m] = b
        u, v = (pinv @ rhs_u, pinv @ rhs_v) if m + taken else (np.zeros(n), np.zeros(n))
        is_free[active] = False
        free = np.flatnonzero(is_free)
        Cf, df = C[free], d[free]
        lo, hi = _scale_interval(Cf, df, u, v)
        if lo <= hi and hi > best[1]:
            best = (u + hi * v, hi, active.copy(), pinv, M)
        if (lo <= hi and hi >= 1.0) or taken >= n:
            break
        excess = (Cf @ (u + v) - df) / scaled[free]
        violated = free[excess > TOLERANCE]
        if violated.size == 0:
            break
        cv = C[violated] @ v
        room = d[violated] - C[violated] @ u
        limits = np.full(len(cv), -np.inf)  # the scale at which each row is reached
        for k in range(len(cv)):
            if cv[k] > 0.0:
                limits[k] = room[k] / cv[k]
        order[taken] = violated[int(np.argmin(limits))]
        taken += 1
    return best


def saturate(problem: TaskProblem, bounds: Rows, Winv: np.ndarray, rcond: float) -> Saturated:
    """The primary level of the module notes; where even the zero task violates a row, stand
    still (always allowed: the kernel's answer is then ``q-dot = 0`` with no row)."""
    qdot, scale, active, pinv, M = _primary(problem.A, problem.b, bounds.C, bounds.d, Winv,
                                            rcond)
    return Saturated(qdot, max(scale, 0.0), tuple(int(k) for k in active), pinv, M)


def objective_scale(bounds: Rows, qdot: np.ndarray, motion: np.ndarray) -> float:
    """The largest ``t`` in ``[0, 1]`` with ``C (qdot + t motion) <= d``, given that ``qdot``
    satisfies the rows."""
    rate = bounds.C @ motion
    room = np.maximum(bounds.d - bounds.C @ qdot, 0.0)
    t = 1.0
    for k in np.flatnonzero(rate > room):
        t = min(t, float(room[k] / rate[k]))
    return max(t, 0.0)


def drift_scale(problem: TaskProblem, qdot: np.ndarray, motion: np.ndarray,
                max_drift: float) -> float:
    """The largest ``t`` in ``[0, 1]`` for which the null-space motion ``t motion`` keeps the
    predicted second-order drift of the tracked rows within ``max_drift``.

    Over a step ``dt`` a row ``a(q)^T q-dot`` moves its point by ``dt a^T q-dot + dt^2/2
    q-dot^T H q-dot`` with ``H = d a / d q`` (the rows' Hessians, e.g. ``dJp`` for the tip).
    The null-space motion adds nothing to first order (``A motion = 0``) but ``t a_r +
    t^2 c_r`` to second order, ``a_r = dt^2 qdot^T H_r motion``, ``c_r = dt^2 / 2 motion^T
    H_r motion``. With ``||t a + t^2 c|| <= t ||a|| + t^2 ||c||`` the bound holds for
    ``t = (-||a|| + sqrt(||a||^2 + 4 ||c|| max_drift)) / (2 ||c||)``. Rows without Hessians
    do not limit ``t``.
    """
    H = problem.row_hessians
    if H is None or H.shape[0] == 0:
        return 1.0
    dt2 = problem.dt ** 2
    Hm = H @ motion  # (r, n): H_r motion
    a = float(dt2 * np.linalg.norm(Hm @ qdot))
    c = float(0.5 * dt2 * np.linalg.norm(Hm @ motion))
    if a + c <= max_drift:
        return 1.0
    if c <= 0.0:
        return max_drift / a
    return float((-a + np.sqrt(a * a + 4.0 * c * max_drift)) / (2.0 * c))
