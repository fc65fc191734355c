"""The unloaded problem reduced to torsion: the start of a cold unloaded solve, and the
unloaded rows of maps (:mod:`ctrqp.mechanics.unloaded`).

With no tip wrench the internal moment vanishes everywhere at an equilibrium (``m(s) = 0``:
nothing loads the robot), so the bending ``u_1xy`` is algebraic in the twist angles and
only the torsion is left to shoot for (eqs. ode_kinematics, kinematics_relations with
``m_xy^b = 0``)::

    u_1xy = sum_i E I_i kappa_i [cos theta_i, sin theta_i] / sum E I_i        (theta_1 = 0)
    u_iz' = -(kappa_i E I_i / G J_i) u_iy,   u_iy = [-sin theta_i, cos theta_i] . u_1xy
    theta_i' = u_iz - u_1z

with ``n`` unknowns ``u_iz(0)`` and the conditions ``u_iz(s_e,i) = 0``. At a solution the
total torque ``sum G J_i u_iz`` vanishes along the robot and the full model's bending
moment stays zero, so ``y_u(0) = [u_z(0), 0, 0]`` solves the full boundary problem too
(to its discretisation, which is the same here: the same segments, steps and tableau
:data:`~ctrqp.mechanics.core.TABLEAU`; on a segment with at most one curved tube the field is
constant, ``u_z' = 0``, and :func:`integrate` takes its steps without the tableau: the same
states to round-off, one addition per step in place of seven stages). :func:`solve` solves
this small problem by damped Newton (:func:`predict`; ``2n - 1`` states and ``n`` tangent
columns in place of ``13 + 2n`` states with ``n + 2`` columns), from zero and then from the
starts of a torsion sweep (:data:`SWEEP`): the full Newton of :mod:`ctrqp.mechanics.stages`
then starts from its solution and usually accepts it without an iteration.

Where no two curved sections overlap (:func:`twisted` is false) nothing twists: ``u_z = 0``,
``theta_i = alpha_i - alpha_1``, the start is ``y_u(0) = 0`` without an integration, and the
backbone is a chain of circular arcs (:mod:`ctrqp.mechanics.arcs`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ctrqp.mechanics import core, reduced_frame
from ctrqp.mechanics.jets import FASTMATH
from ctrqp.mechanics.state import segment_stiffness

__all__ = ["SWEEP", "SWEEP_HALVINGS", "SWEEP_ITER", "VALUES_BELOW", "integrate", "predict",
           "residual", "solve", "start", "twisted", "warm_start"]


@njit(cache=True, fastmath=FASTMATH)
def twisted(curved):
    """Whether some segment has two curved tubes (``curved`` of
    :func:`~ctrqp.mechanics.core.layout`): elsewhere the unloaded equilibrium has no twist."""
    for g in range(curved.shape[0]):
        count = 0
        for i in range(curved.shape[1]):
            count += curved[g, i]
        if count > 1:
            return True
    return False


@njit(cache=True, fastmath=FASTMATH)
def _coefficients(tp, present, curved, g, length, co):
    """Rows of ``co`` for segment ``g``: ``E I_i kappa_i / sum E I`` of the curved tubes,
    ``-length kappa_i E I_i / G J_i`` of the curved tubes, ``length`` where tube ``i`` is
    present (zeros elsewhere)."""
    K = segment_stiffness(tp, present, g)
    for i in range(tp.shape[0]):
        bent = curved[g, i]
        co[0, i] = tp[i, 0] * tp[i, 2] / K if bent else 0.0
        co[1, i] = -length * tp[i, 2] * tp[i, 0] / tp[i, 1] if bent else 0.0
        co[2, i] = length if present[g, i] else 0.0


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _rhs(co, x, kk, st, wk):
    """``kk[st] = length f(x)`` and its tangent columns on a segment of coefficients ``co``
    (:func:`_coefficients`); ``x`` rows ``[theta_2..theta_n, u_1z..u_nz]`` and, where it has
    ``2n`` rows, the twist angle ``psi_1`` of tube 1 (``psi_1' = u_1z``); columns ``[value,
    d/du_1z(0) .. d/du_nz(0)]``; ``wk`` (4 x the larger of the columns and ``n``) scratch:
    ``u_x``, ``u_y`` by column (the bending ``u_1xy`` of the value in ``wk[:2, 0]`` on
    return), ``sin``, ``cos theta_i`` by tube."""
    n = co.shape[1]
    nc = x.shape[1]
    wk[0, 0] = co[0, 0]
    wk[1, 0] = 0.0
    for k in range(1, nc):
        wk[0, k] = 0.0
        wk[1, k] = 0.0
    for i in range(1, n):
        w = co[0, i]
        if w != 0.0:
            s, c = math.sin(x[i - 1, 0]), math.cos(x[i - 1, 0])
            wk[2, i], wk[3, i] = s, c
            wk[0, 0] += w * c
            wk[1, 0] += w * s
            for k in range(1, nc):
                wk[0, k] -= w * s * x[i - 1, k]
                wk[1, k] += w * c * x[i - 1, k]
    for k in range(nc):
        kk[st, n - 1, k] = co[1, 0] * wk[1, k]
    for i in range(1, n):
        row = n - 1 + i
        a = co[1, i]
        if a == 0.0:
            for k in range(nc):
                kk[st, row, k] = 0.0
            continue
        s, c = wk[2, i], wk[3, i]
        ds = s * wk[1, 0] + c * wk[0, 0]
        kk[st, row, 0] = a * (c * wk[1, 0] - s * wk[0, 0])
        for k in range(1, nc):
            kk[st, row, k] = a * (c * wk[1, k] - s * wk[0, k] - x[i - 1, k] * ds)
    for i in range(1, n):
        for k in range(nc):
            kk[st, i - 1, k] = co[2, i] * (x[n - 1 + i, k] - x[n - 1, k])
    if x.shape[0] == 2 * n:
        for k in range(nc):
            kk[st, 2 * n - 1, k] = co[2, 0] * x[n - 1, k]


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _combine(y, k, h, W, row, count, out):
    """``out = y + h sum_{m < count} W[row, m] k[m]`` (a stage or the step of the tableau;
    ``out`` may be ``y``; indices, not views, in the inner loop)."""
    for r in range(y.shape[0]):
        for c in range(y.shape[1]):
            v = y[r, c]
            for m in range(count):
                v += h * W[row, m] * k[m, r, c]
            out[r, c] = v


@njit(cache=True, fastmath=FASTMATH)
def _untwisted_segment(tp, present, co, length, nsteps, x, F, nodes, j):
    """Advance ``x`` (and, with ``record``, the frame ``F`` and the nodes from ``j``) over a
    segment of coefficients ``co`` where at most one tube is curved, without the tableau;
    returns the next node. There ``u_z' = 0`` (``u_iy = 0`` for the curved tube, ``kappa_i = 0``
    for the others) and the angles turn at the constant rates ``u_iz - u_1z`` (``psi_1`` at
    ``u_1z``), so each of the ``nsteps`` steps adds ``h length f`` exactly as the tableau would
    (to round-off), and the frame is a helix (:func:`~ctrqp.mechanics.reduced_frame.helix`:
    exact, where the tableau has its discretisation error)."""
    n = co.shape[1]
    d = np.zeros(x.shape)
    for k in range(x.shape[1]):
        for i in range(1, n):
            d[i - 1, k] = co[2, i] * (x[n - 1 + i, k] - x[n - 1, k])
        if x.shape[0] == 2 * n:
            d[2 * n - 1, k] = co[2, 0] * x[n - 1, k]
    bent = 0
    for i in range(n):
        if co[0, i] != 0.0:
            bent = i
    theta0 = x[bent - 1, 0] if bent > 0 else 0.0
    h = 1.0 / nsteps
    for _ in range(nsteps):
        for r in range(x.shape[0]):
            for k in range(x.shape[1]):
                x[r, k] += h * d[r, k]
        if F.shape[0] > 0:
            reduced_frame.record_nodes(tp, present, x, nodes, j)
            j += 1
    if F.shape[0] > 0:
        theta1 = x[bent - 1, 0] if bent > 0 else 0.0
        reduced_frame.helix(F, theta0, theta1, co[0, bent], x[n - 1 + bent, 0], length)
    return j


@njit(cache=True, fastmath=FASTMATH)
def integrate(tp, q, uz, max_step, record, jacobian, tangent=True):
    """The reduced problem from ``u_z(0) = uz`` on the full model's grid and tableau:
    ``(x, frame, nodes)``, ``x`` the states at the tip (rows of :func:`_rhs`, columns value
    and ``d/du_z(0)``, with ``jacobian`` then ``d/dq``). With ``record``, also ``psi_1``, the
    tip ``frame = [R (row-major), p]`` (12 x the columns) and the Jacobi frames at the base
    and every step (:func:`~ctrqp.mechanics.reduced_frame.record_nodes`); else those are empty
    (see :mod:`ctrqp.mechanics.reduced_frame`). The frame has the columns of ``x`` with
    ``jacobian``, else its value only; ``jacobian`` needs ``record`` and segments of
    positive length. Without ``jacobian``, segments with at most one curved tube are taken by
    :func:`_untwisted_segment`; with it every segment goes through the tableau, so that the
    columns along ``q`` (``J``) have the full model's discretisation (the exact helix moved
    ``J`` by up to 9e-9 relative from ``robot.kinematics``), and the states are the same to
    round-off (tested). Without ``tangent`` (then neither ``record`` nor ``jacobian``) ``x``
    has the value column alone: the same values, bit for bit (tested)."""
    n = tp.shape[0]
    A, bw = core.TABLEAU
    stages = bw.shape[1]
    s_dep, e_dep, present, curved, nominal = core.layout(tp, q)
    x, F = reduced_frame.initial(tp, q, uz, record, jacobian, tangent)
    total = 1
    for g in range(nominal.shape[0] if record else 0):
        total += core.steps_of(tp, nominal, curved, g, max_step, 0.0)
    nodes = np.zeros((total if record else 0, 2, n, n))
    if record:
        reduced_frame.record_nodes(tp, present[0], x, nodes, 0)
    kk = np.zeros((stages, x.shape[0], x.shape[1]))
    xt = np.empty(x.shape)
    kf = np.zeros((stages, F.shape[0], F.shape[1]))
    Ft = np.empty(F.shape)
    wk = np.zeros((4, max(x.shape[1], n)))
    co = np.zeros((3, n))
    dl = np.zeros(x.shape[1])
    j = 1
    for g in range(nominal.shape[0]):
        nsteps = core.steps_of(tp, nominal, curved, g, max_step, 0.0)
        h = 1.0 / nsteps
        _coefficients(tp, present, curved, g, nominal[g], co)
        if not jacobian and not twisted(curved[g:g + 1]):
            j = _untwisted_segment(tp, present[g], co, nominal[g], nsteps, x, F, nodes, j)
            continue
        if jacobian:
            reduced_frame.length_columns(n, s_dep[g], e_dep[g], nominal[g], dl)
        for _ in range(nsteps):
            for st in range(stages):
                _combine(x, kk, h, A, st, st, xt)
                _rhs(co, xt, kk, st, wk)
                if record:
                    _combine(F, kf, h, A, st, st, Ft)
                    reduced_frame.frame_rhs(nominal[g], wk, xt[n - 1], Ft, kf[st])
                if jacobian:
                    reduced_frame.add_length_terms(dl, kk[st])
                    reduced_frame.add_length_terms(dl, kf[st])
            _combine(x, kk, h, bw, 0, stages, x)
            if record:
                _combine(F, kf, h, bw, 0, stages, F)
                reduced_frame.record_nodes(tp, present[g], x, nodes, j)
                j += 1
    return x, F, nodes


@njit(cache=True, fastmath=FASTMATH)
def _evaluate(tp, q, uz, max_step, record, jacobian, tangent=True):
    """``(b, B, x, frame, nodes)``: :func:`residual` with the arrays of :func:`integrate`
    (``B`` empty without ``tangent``)."""
    n = tp.shape[0]
    x, F, nodes = integrate(tp, q, uz, max_step, record, jacobian, tangent)
    return x[n - 1:2 * n - 1, 0].copy(), x[n - 1:2 * n - 1, 1:1 + n].copy(), x, F, nodes


@njit(cache=True, fastmath=FASTMATH)
def residual(tp, q, uz, max_step):
    """``(b, B)``: the torsion at the tube ends ``b_i = u_iz(s_e,i)`` of the reduced problem
    from ``u_z(0) = uz`` and ``B = d b / d u_z(0)``, on the full model's grid and tableau."""
    b, B, _, _, _ = _evaluate(tp, q, uz, max_step, False, False)
    return b, B


SWEEP = (-2.0, 2.0, -4.0, 4.0, -6.0, 6.0, -8.0, 8.0, -10.0, 10.0)
"""Offsets (1/m) of ``u_1z(0)`` from which :func:`solve` tries again where Newton from zero
fails, smallest first (the full model's torsion sweep,
:func:`~ctrqp.mechanics.stages.restarts`, tries the same)."""

SWEEP_ITER = 10
"""Newton iterations from each start of :data:`SWEEP` (line search: up to
:data:`SWEEP_HALVINGS` halvings), here and in the full model's sweep."""

SWEEP_HALVINGS = 8
"""Halvings of the line search from each start of :data:`SWEEP`."""


VALUES_BELOW = 0.5
"""Line-search steps below this fraction of the Newton step are tried on the values alone
(:func:`predict`; the tangent columns only where the step is accepted): the trials of a
stagnating Newton cost a fraction of a full integration."""


@njit(cache=True, fastmath=FASTMATH)
def predict(tp, q, uz0, max_step, tol, max_iter, max_halvings, record_below=0.0,
            jacobian=False):
    """Damped Newton on the reduced problem from ``u_z(0) = uz0`` (Armijo backtracking on
    ``|b|^2``, as :func:`~ctrqp.mechanics.core.newton`): ``(u_z(0), converged, x, frame, nodes,
    recorded)``, the arrays of :func:`integrate` at the last point accepted. A full step from
    a residual below ``record_below`` (1/m; where the next point is likely the solution) is
    integrated with ``record`` (and ``jacobian``), which changes no value (with ``jacobian``,
    none but round-off: see :func:`integrate`): ``recorded`` says whether the arrays returned
    carry them. Trials shorter than :data:`VALUES_BELOW` of the Newton step integrate the
    values alone (the same bits)."""
    uz = uz0.copy()
    b, B, x, F, nodes = _evaluate(tp, q, uz, max_step, False, False)
    recorded = False
    sq = np.sum(b * b)
    for _ in range(max_iter):
        if not sq < np.inf:
            return uz, False, x, F, nodes, False
        size = np.max(np.abs(b))
        if size <= tol:
            return uz, True, x, F, nodes, recorded
        delta = np.linalg.solve(B, -b)
        t = 1.0
        accepted = False
        for _ in range(max_halvings + 1):
            trial = uz + t * delta
            rec = t == 1.0 and size < record_below
            tangent = t >= VALUES_BELOW
            b2, B2, x2, F2, nodes2 = _evaluate(tp, q, trial, max_step, rec, jacobian and rec,
                                               tangent)
            sq2 = np.sum(b2 * b2)
            if sq2 <= (1.0 - 1e-4 * t) * sq:
                if not tangent:  # the accepted point with its columns
                    b2, B2, x2, F2, nodes2 = _evaluate(tp, q, trial, max_step, False, False)
                    sq2 = np.sum(b2 * b2)
                uz, b, B, sq, x, F, nodes, recorded = trial, b2, B2, sq2, x2, F2, nodes2, rec
                accepted = True
                break
            t *= 0.5
        if not accepted:
            return uz, False, x, F, nodes, False
    return uz, bool(np.max(np.abs(b)) <= tol), x, F, nodes, recorded


@njit(cache=True, fastmath=FASTMATH)
def solve(tp, q, max_step, tol, max_iter, max_halvings, record_below=0.0, jacobian=False):
    """The reduced problem's solution ``(u_z(0), converged, x, frame, nodes, recorded)``
    (:func:`predict`): Newton from zero (``max_iter`` iterations, ``max_halvings`` halvings),
    then from the starts ``u_1z(0) = du`` of :data:`SWEEP` (:data:`SWEEP_ITER`,
    :data:`SWEEP_HALVINGS`) until one converges -- deterministic. Where none does, the
    arrays are those of the last attempt (empty where it failed in LAPACK)."""
    n = tp.shape[0]
    uz0 = np.zeros(n)
    try:
        out = predict(tp, q, uz0, max_step, tol, max_iter, max_halvings, record_below, jacobian)
    except Exception:  # a singular B in numba's LAPACK call
        out = (uz0.copy(), False, np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 2, n, n)),
               False)
    for du in SWEEP:
        if out[1]:
            break
        uz0[0] = du
        try:
            out = predict(tp, q, uz0, max_step, tol, SWEEP_ITER, SWEEP_HALVINGS, record_below,
                          jacobian)
        except Exception:
            pass
    if not out[1]:
        return np.zeros(n), False, out[2], out[3], out[4], False
    return out


@njit(cache=True, fastmath=FASTMATH)
def start(tp, q, max_step, tol, max_iter, max_halvings):
    """The start ``y_u(0)`` of a cold unloaded Newton: zero where the configuration has no
    twist (:func:`twisted`) or the reduced problem is not solved, else ``[u_z(0), 0, 0]`` from
    :func:`solve`."""
    yu = np.zeros(tp.shape[0] + 2)
    if not twisted(core.layout(tp, q)[3]):
        return yu
    uz, ok, _, _, _, _ = solve(tp, q, max_step, tol, max_iter, max_halvings)
    if ok:
        yu[:tp.shape[0]] = uz
    return yu


@njit(cache=True, fastmath=FASTMATH)
def warm_start(tp, q, yu, max_step, tol, max_iter, max_halvings):
    """The start ``y_u(0)`` of a warm unloaded solve from its neighbour's ``yu``: zero where
    the configuration has no twist (:func:`twisted`), else ``[u_z(0), 0, 0]`` from
    :func:`predict` started at the torsions ``yu[:n]`` (it follows the neighbour's branch);
    ``yu`` where that Newton does not converge."""
    n = tp.shape[0]
    out = np.zeros(n + 2)
    if not twisted(core.layout(tp, q)[3]):
        return out
    try:
        uz, ok, _, _, _, _ = predict(tp, q, yu[:n].copy(), max_step, tol, max_iter,
                                     max_halvings)
    except Exception:  # a singular B in numba's LAPACK call
        return yu.copy()
    if not ok:
        return yu.copy()
    out[:n] = uz
    return out
