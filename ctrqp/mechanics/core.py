"""Numba core of the Cosserat-rod model: segments, right-hand side, fixed-step Runge-Kutta,
boundary residual.

State ``y`` (all jets, see :mod:`ctrqp.mechanics.jets`), for ``n`` tubes::

    [R (9, row-major), p (3), theta_2..theta_n, u_1z..u_nz, m_x^b, m_y^b]

Inputs ``x = [q (2n), F (3), L (3), y_u(0) (n + 2)]`` (the paper's x, eq. boundary_definition).

The arc length is cut at the breakpoints -- tube ends ``s_e,i = beta_i + l_i``, curvature
transitions ``s_t,i = beta_i + l_s,i`` (where > 0) and requested body points -- and each segment
``[s_a, s_b]`` is integrated on a normalised parameter ``sigma in [0, 1]`` with
``dy/dsigma = (s_b - s_a) f(y)``. The segment length is a jet in ``beta``, so derivatives of
the solution with respect to ``beta`` include the motion of the breakpoints, and the jump
conditions of eq. transition hold by construction. The state itself is continuous across
breakpoints (``h`` is the identity on the tubes that continue; an ended tube's ``theta_i`` and
``u_iz`` freeze, which keeps ``u_iz(s_e,i)`` available at the tip for eq. boundary_definition).

Ties between breakpoints (two at the same arc length) are ordered points first, then
curvature transitions, then tube ends from the outermost tube in; a transition at or behind the
base plane (``s_t,i <= 0``) is clipped to ``s = 0`` and does not depend on ``beta_i``. At such a
tie the map q -> shape has a kink and the derivatives returned are the one-sided derivatives
of the configuration in which that order holds (always finite).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ctrqp.mechanics.fused import rhs as fused_rhs
from ctrqp.mechanics.jets import (
    FASTMATH,
    NRT,
    jaxpy,
    jcross,
    jfma,
    jmul,
    jmul_sparse,
    jscale,
    jsincos,
    jsub,
    jzero,
    pair_count,
    sparsity,
)
from ctrqp.mechanics.state import IP, ITH, segment_stiffness, state_size
from ctrqp.mechanics.tableau import RK6

TABLEAU = RK6
"""The fixed-step scheme ``(A, b)`` (see :mod:`ctrqp.mechanics.tableau`)."""

STAGES = TABLEAU[1].shape[1]
"""Right-hand-side evaluations per step."""

INTEGRATOR = "RK6"
"""Name of the fixed-step scheme (benchmark tables)."""

STEP_BOUND = 0.009
"""Step bound (m) for :data:`TABLEAU` from the accuracy study (README; with
:data:`CURVATURE_SCALE` and :data:`LOAD_CURVATURE_SCALE`): against SciPy DOP853, worst over
100 honest benchmark configurations (seed 1) tip 1.1e-9 m, J 5.1e-8, C 2.7e-8, dJ 1.7e-6, dC
8.0e-8 (relative), where the first release's RK4 at 3 mm gave 5.0e-8 m, 9.6e-6, 5.1e-6,
1.4e-4, 1.2e-5. The robots' default ``max_step`` should be this."""



@njit(cache=True, fastmath=FASTMATH)
def layout(tp, q):
    """Breakpoints and integration segments of configuration ``q``.

    ``tp`` rows: ``[E I, G J, kappa, l_s, l]`` per tube. Returns, per segment: the tube whose
    ``beta`` moves its start / end (-1: none), the present and curved masks, and its nominal
    length.
    """
    n = tp.shape[0]
    val = np.empty(2 * n)
    dep = np.empty(2 * n, np.int64)
    kind = np.empty(2 * n, np.int64)  # 1 transition, 2 end
    clipped = np.zeros(n, np.bool_)
    nb = 0
    for i in range(n):
        beta = q[2 * i + 1]
        st = beta + tp[i, 3]
        if st > 0.0:
            val[nb] = st
            dep[nb] = i
            kind[nb] = 1
            nb += 1
        else:
            clipped[i] = True
        val[nb] = beta + tp[i, 4]
        if i > 0:  # an outer tube never ends after an inner one (validated up to round-off)
            val[nb] = min(val[nb], q[2 * i - 1] + tp[i - 1, 4])
        dep[nb] = i
        kind[nb] = 2
        nb += 1
    # insertion sort by (value, kind, end order: outer tubes first)
    order = np.arange(nb)
    for a in range(1, nb):
        k = order[a]
        b = a - 1
        while b >= 0:
            o = order[b]
            later = False
            if val[o] > val[k]:
                later = True
            elif val[o] == val[k]:
                if kind[o] > kind[k]:
                    later = True
                elif kind[o] == kind[k] and kind[k] == 2 and dep[o] < dep[k]:
                    later = True
            if not later:
                break
            order[b + 1] = o
            b -= 1
        order[b + 1] = k
    s_dep = np.empty(nb, np.int64)
    e_dep = np.empty(nb, np.int64)
    present = np.zeros((nb, n), np.bool_)
    curved = np.zeros((nb, n), np.bool_)
    nominal = np.empty(nb)
    ended = np.zeros(n, np.bool_)
    bent = clipped.copy()
    prev_dep = -1
    prev_val = 0.0
    for g in range(nb):
        k = order[g]
        s_dep[g] = prev_dep
        e_dep[g] = dep[k]
        nominal[g] = val[k] - prev_val
        for i in range(n):
            present[g, i] = not ended[i]
            curved[g, i] = bent[i] and not ended[i]
        if kind[k] == 1:
            bent[dep[k]] = True
        else:
            ended[dep[k]] = True
        prev_dep = dep[k]
        prev_val = val[k]
    return s_dep, e_dep, present, curved, nominal


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def rhs(T, y, d, g, tp, present, curved, M, R, wk, sp):
    """``T[d:d+NS] = L f(T[y:y+NS])`` on segment ``g`` (eqs. ode_kinematics,
    kinematics_relations) composed of generic jet operations: the reference that the fused
    kernels of :mod:`ctrqp.mechanics.fused` (:func:`evaluate_rhs`) are tested against. Inputs
    ``X`` sit at rows 0.., the length jet at row NX, scratch rows at ``wk``; ``sp``
    (4 x (M + 1) integers) is scratch for the sparsity of the length and force jets (see
    :func:`~ctrqp.mechanics.jets.jmul_sparse`)."""
    n = tp.shape[0]
    lj = 3 * n + 8
    iF = 2 * n
    iuz = ITH + n - 1
    im = iuz + n
    ux = wk
    uy = wk + 1
    mz = wk + 2
    t1 = wk + 3
    uxL = wk + 4
    uyL = wk + 5
    uzL = wk + 6
    rtf = wk + 7
    sparsity(T, lj, M, sp, 0)
    for r in range(3):
        sparsity(T, iF + r, M, sp, 1 + r)
    invK = 1.0 / segment_stiffness(tp, present, g)  # over the present tubes
    # u_1xy = (m_xy + sum_i [c theta_i, s theta_i] E I_i kappa_i) / sum E I_i
    jscale(T, ux, invK, y + im)
    jscale(T, uy, invK, y + im + 1)
    if curved[g, 0]:
        T[ux, 0] += tp[0, 0] * tp[0, 2] * invK
    for i in range(1, n):
        if curved[g, i]:
            s_i = wk + 8 + 2 * i
            c_i = wk + 9 + 2 * i
            jsincos(T, s_i, c_i, y + ITH + i - 1, M, R)
            w = tp[i, 0] * tp[i, 2] * invK
            jaxpy(T, ux, w, c_i)
            jaxpy(T, uy, w, s_i)
    # m_z^b = G sum J_i u_iz
    jzero(T, mz)
    for i in range(n):
        if present[g, i]:
            jaxpy(T, mz, tp[i, 1], y + iuz + i)
    # u_iz' = -kappa_i E I_i / (G J_i) u_iy,  u_iy = [-s theta_i, c theta_i] u_1xy
    for i in range(n):
        row = d + iuz + i
        if curved[g, i]:
            if i == 0:
                jmul_sparse(T, row, lj, uy, 1.0, False, M, R, sp, 0)
            else:
                s_i = wk + 8 + 2 * i
                c_i = wk + 9 + 2 * i
                jmul(T, t1, c_i, uy, M, R)
                jfma(T, t1, s_i, ux, -1.0, M, R)
                jmul_sparse(T, row, lj, t1, 1.0, False, M, R, sp, 0)
            jscale(T, row, -tp[i, 2] * tp[i, 0] / tp[i, 1], row)
        else:
            jzero(T, row)
    # theta_i' = u_iz - u_1z
    for i in range(1, n):
        row = d + ITH + i - 1
        if present[g, i]:
            jsub(T, t1, y + iuz + i, y + iuz)
            jmul_sparse(T, row, lj, t1, 1.0, False, M, R, sp, 0)
        else:
            jzero(T, row)
    # R' = R (L u)^, p' = L R e3
    jmul_sparse(T, uxL, lj, ux, 1.0, False, M, R, sp, 0)
    jmul_sparse(T, uyL, lj, uy, 1.0, False, M, R, sp, 0)
    jmul_sparse(T, uzL, lj, y + iuz, 1.0, False, M, R, sp, 0)
    for r in range(3):  # row r of R' = (row r of R) x (L u)
        jcross(T, d + 3 * r, y + 3 * r, uxL, M, R)
        jmul_sparse(T, d + IP + r, lj, y + 3 * r + 2, 1.0, False, M, R, sp, 0)
    # m_xy' = (-u^ m - e3^ R^T F)_xy
    #   m_x' = -u_y m_z + u_z m_y + (R^T F)_y,  m_y' = -u_z m_x + u_x m_z - (R^T F)_x
    dmx = d + im
    dmy = d + im + 1
    jmul(T, dmx, uzL, y + im + 1, M, R)
    jfma(T, dmx, uyL, mz, -1.0, M, R)
    jmul(T, dmy, uxL, mz, M, R)
    jfma(T, dmy, uzL, y + im, -1.0, M, R)
    for col in range(2):
        jzero(T, rtf)
        for r in range(3):
            jmul_sparse(T, rtf, iF + r, y + 3 * r + col, 1.0, True, M, R, sp, 1 + r)
        if col == 0:
            jmul_sparse(T, dmy, lj, rtf, -1.0, True, M, R, sp, 0)
        else:
            jmul_sparse(T, dmx, lj, rtf, 1.0, True, M, R, sp, 0)


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def initial_state(T, y, n, M, R, wk):
    """Initial conditions (eq. initial_cond) from the input jets at rows 0.. of ``T``."""
    NC = T.shape[1]
    iyu = 2 * n + 6
    iuz = ITH + n - 1
    im = iuz + n
    ang = wk
    t1 = wk + 1
    s = wk + 2
    c = wk + 3
    for r in range(state_size(n)):
        jzero(T, y + r)
    # R(0) = R_z(alpha_1 - beta_1 u_1z(0))
    jmul(T, t1, 1, iyu, M, R)
    jsub(T, ang, 0, t1)
    jsincos(T, s, c, ang, M, R)
    for k in range(NC):
        T[y, k] = T[c, k]
        T[y + 1, k] = -T[s, k]
        T[y + 3, k] = T[s, k]
        T[y + 4, k] = T[c, k]
    T[y + 8, 0] = 1.0
    # theta_i(0) = alpha_i - alpha_1 - (beta_i u_iz(0) - beta_1 u_1z(0))
    for i in range(1, n):
        row = y + ITH + i - 1
        for k in range(NC):
            T[row, k] = T[2 * i, k] - T[0, k] + T[t1, k]
        jfma(T, row, 2 * i + 1, iyu + i, -1.0, M, R)
    for i in range(n):
        for k in range(NC):
            T[y + iuz + i, k] = T[iyu + i, k]
    for k in range(NC):
        T[y + im, k] = T[iyu + n, k]
        T[y + im + 1, k] = T[iyu + n + 1, k]


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def moving_length(T, row, s_dep, w_s, e_dep, w_e, value):
    """Length jet ``w_s beta_s + w_e beta_e + const`` into ``row`` (inputs at rows 0..); the
    value part is ``value`` (the constant is implied by it)."""
    jzero(T, row)
    if s_dep >= 0:
        jaxpy(T, row, w_s, 2 * s_dep + 1)
    if e_dep >= 0:
        jaxpy(T, row, w_e, 2 * e_dep + 1)
    T[row, 0] = value


STEP_OFFSET = 0.381966
"""Offset of the step-count rounding, so that round segment lengths are not at a jump."""


@njit(cache=True, fastmath=FASTMATH)
def segment_steps(length, max_step):
    """Steps on a segment: ``ceil(length / max_step - STEP_OFFSET)``, at least 2 (1 for an
    empty segment; a single step of the sixth-order scheme on a strongly curved tip segment
    was the largest error of the accuracy study).

    The count is fixed by the nominal configuration, so that the derivatives are those of the
    discrete scheme. It changes where a segment length crosses ``(k + STEP_OFFSET) max_step``
    (a jump of the size of the truncation error); the offset keeps those points away from
    round lengths (multiples of ``max_step / 2``), where users' configurations tend to sit.
    """
    if length <= 0.0:
        return 1
    return max(2, int(np.ceil(length / max_step - STEP_OFFSET)))


CURVATURE_SCALE = 10.0
"""Pre-curvature (1/m) up to which a segment's step bound is ``max_step``; where a tube of
larger pre-curvature ``kappa`` is curved, the bound shrinks to ``max_step CURVATURE_SCALE /
kappa``. In the accuracy study the short, strongly curved segments (the paper robot's tube 1,
20 1/m, at the tip) gave the largest errors: halving their steps cut the worst errors over
100 honest configurations from J 1.8e-6, dJ 5.4e-5 to J 7.7e-7, dJ 5.3e-6 for 15 % more
right-hand-side evaluations."""


LOAD_CURVATURE_SCALE = 20.0
"""Bending curvature (1/m) that the tip wrench may cause on a segment (the bound of
:func:`load_curvatures`, which overestimates it) up to which its step bound is ``max_step``;
above it the bound shrinks to ``max_step LOAD_CURVATURE_SCALE / bend``. In the accuracy study
(honest set, 100 configurations, seed 1) the largest errors came from straight segments bent
by the load (0.31 N on tube 1 alone: J 3.1e-6, dJ 2.1e-5 at 9 mm); with this bound the worst
case at 9 mm is J 5.1e-8, dJ 1.7e-6, for 21 % more steps on the loaded configurations (a
bound of 5 1/m gave J 2.5e-8, dJ 9.6e-7 for 170 % more)."""


MAX_LOAD_REFINEMENT = 4.0
"""The load shrinks a segment's step bound at most this many times (the honest benchmark
sets of seeds 0-2, 300 configurations up to 0.43 N, need at most 3.4): an extreme wrench
(say 1e3 N m, where no equilibrium exists) must not multiply the cost of every integration
of the solver's fallbacks without bound."""


@njit(cache=True, fastmath=FASTMATH)
def load_curvatures(tp, present, nominal, w):
    """Per segment, a bound on the bending curvature that the tip wrench ``w = [F, L]``
    causes there: ``(|L| + |F| l_g) / sum E I`` over the present tubes, ``l_g`` the arc
    length from the segment's start to the tip (global equilibrium: ``m(s) = L + (p_tip -
    p(s)) x F`` and ``|p_tip - p(s)| <= l_g``). Zero everywhere without a load; a function
    of the inputs only, so that the step counts are fixed by the configuration and the
    wrench, not by the shooting unknowns."""
    nseg = nominal.shape[0]
    bends = np.zeros(nseg)
    force = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    moment = math.sqrt(w[3] * w[3] + w[4] * w[4] + w[5] * w[5])
    if force == 0.0 and moment == 0.0:
        return bends
    lever = 0.0
    for g in range(nseg - 1, -1, -1):
        lever += max(nominal[g], 0.0)
        bends[g] = (moment + force * lever) / segment_stiffness(tp, present, g)
    return bends


@njit(cache=True, fastmath=FASTMATH)
def steps_of(tp, nominal, curved, g, max_step, bend):
    """Steps on segment ``g``: :func:`segment_steps` with the bound ``max_step``, scaled down
    where a strongly pre-curved tube is curved (:data:`CURVATURE_SCALE`) and where the load
    bends the segment strongly (``bend`` from :func:`load_curvatures`,
    :data:`LOAD_CURVATURE_SCALE`, at most :data:`MAX_LOAD_REFINEMENT` times)."""
    bound = max_step
    for i in range(tp.shape[0]):
        if curved[g, i] and tp[i, 2] > CURVATURE_SCALE:
            bound = min(bound, max_step * CURVATURE_SCALE / tp[i, 2])
    if bend > LOAD_CURVATURE_SCALE:
        bound = min(bound, max_step * max(LOAD_CURVATURE_SCALE / bend, 1.0 / MAX_LOAD_REFINEMENT))
    return segment_steps(nominal[g], bound)


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def evaluate_rhs(T, y, d, g, tp, present, curved, M, R, wk, sp):
    """The right-hand side in jets: the hand-fused kernels (:func:`ctrqp.mechanics.fused.rhs`,
    equal to :func:`rhs`)."""
    fused_rhs(T, y, d, g, tp, present, curved, M, R, wk, sp)


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def _pass(F, dst, src, size, used, c, k):
    """``F[dst:] = F[src:] + c[0] F[k[0]:] + ... `` (``used`` terms, added in order) over
    ``size`` entries; ``c`` and ``k`` tuples of six."""
    c0, c1, c2, c3, c4, c5 = c
    k0, k1, k2, k3, k4, k5 = k
    if used == 1:
        for e in range(size):
            F[dst + e] = F[src + e] + c0 * F[k0 + e]
    elif used == 2:
        for e in range(size):
            F[dst + e] = F[src + e] + c0 * F[k0 + e] + c1 * F[k1 + e]
    elif used == 3:
        for e in range(size):
            F[dst + e] = F[src + e] + c0 * F[k0 + e] + c1 * F[k1 + e] + c2 * F[k2 + e]
    elif used == 4:
        for e in range(size):
            F[dst + e] = (F[src + e] + c0 * F[k0 + e] + c1 * F[k1 + e] + c2 * F[k2 + e]
                          + c3 * F[k3 + e])
    elif used == 5:
        for e in range(size):
            F[dst + e] = (F[src + e] + c0 * F[k0 + e] + c1 * F[k1 + e] + c2 * F[k2 + e]
                          + c3 * F[k3 + e] + c4 * F[k4 + e])
    else:
        for e in range(size):
            F[dst + e] = (F[src + e] + c0 * F[k0 + e] + c1 * F[k1 + e] + c2 * F[k2 + e]
                          + c3 * F[k3 + e] + c4 * F[k4 + e] + c5 * F[k5 + e])


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def combine(F, NC, o, y, h, weights, row, count, K, NS):
    """``T[o:o+NS] = T[y:y+NS] + h sum_j weights[row, j] T[K_j:K_j+NS]`` over the stage blocks
    ``K_j = K + j NS``, ``j < count`` (zero weights skipped, terms added in order; ``o`` may
    equal ``y``), on ``F``, the flat view of ``T`` (``NC`` columns), where a block of rows is
    one contiguous run: up to six terms per pass over it, so one pass for every row of
    :data:`TABLEAU` (unsigned offsets, so that the compiler can vectorise the passes)."""
    size = np.uint64(NS * NC)
    src = np.uint64(y * NC)
    dst = np.uint64(o * NC)
    zero = np.uint64(0)
    used = 0
    c0 = c1 = c2 = c3 = c4 = c5 = 0.0
    k0 = k1 = k2 = k3 = k4 = k5 = zero
    for j in range(count):
        if weights[row, j] == 0.0:
            continue
        c = h * weights[row, j]
        k = np.uint64((K + j * NS) * NC)
        if used == 0:
            c0, k0 = c, k
        elif used == 1:
            c1, k1 = c, k
        elif used == 2:
            c2, k2 = c, k
        elif used == 3:
            c3, k3 = c, k
        elif used == 4:
            c4, k4 = c, k
        else:
            c5, k5 = c, k
        used += 1
        if used == 6:
            _pass(F, dst, src, size, used, (c0, c1, c2, c3, c4, c5), (k0, k1, k2, k3, k4, k5))
            src = dst
            used = 0
    if used > 0:
        _pass(F, dst, src, size, used, (c0, c1, c2, c3, c4, c5), (k0, k1, k2, k3, k4, k5))


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def rk_step(T, F, A, b, y, out, h, g, tp, present, curved, M, R, stages, sp):
    """One step of size ``h`` (in the normalised parameter) of the explicit Runge-Kutta
    tableau ``(A, b)`` from rows ``y`` into rows ``out`` (may equal ``y``); ``F`` is the flat
    view of ``T``; ``stages`` is the first of the ``1 + s`` state blocks of scratch (the
    stage input, then the ``s`` stage derivatives) followed by the RHS scratch rows; ``sp``
    see :func:`rhs`."""
    NS = state_size(tp.shape[0])
    s = b.shape[1]
    yt = stages
    K = yt + NS
    wk = K + s * NS
    NC = T.shape[1]
    evaluate_rhs(T, y, K, g, tp, present, curved, M, R, wk, sp)
    for i in range(1, s):
        combine(F, NC, yt, y, h, A, i, i, K, NS)
        evaluate_rhs(T, yt, K + i * NS, g, tp, present, curved, M, R, wk, sp)
    combine(F, NC, out, y, h, b, 0, s, K, NS)


@njit(cache=True, fastmath=FASTMATH)
def integrate(tp, q, T, points, max_step, M, R, Ypts, path, nodes):
    """Integrate the jets from ``s = 0`` to the tip (fixed steps of :data:`TABLEAU`, see
    :func:`segment_steps`).

    ``T`` holds the input jets ``X`` in rows ``0 .. 3n+7`` and room for the state and
    scratch (see :func:`work_rows`). Writes the state values after every step into ``path``
    (rows ``[s, y...]``, see :func:`path_rows`) and the jets at each body point (fixed arc
    lengths ``points``, ascending) into ``Ypts``. A body point is reached by a side step
    from the grid node before it, of length ``s_j - s_node`` (a jet: the node moves with
    beta), so body points never change the grid or the tip values. Where ``nodes`` has rows
    (as many as ``path``), the jets of the state at every grid node go there too (row ``k`` at
    the arc length ``path[k, 0]``). Returns ``(row of the tip state in T, RHS evaluations,
    path rows used)``.
    """
    n = tp.shape[0]
    NS = state_size(n)
    lj = 3 * n + 8
    y = lj + 1
    yp = y + NS
    stages = yp + NS
    s_dep, e_dep, present, curved, nominal = layout(tp, q)
    bends = load_curvatures(tp, present, nominal, T[2 * n:2 * n + 6, 0])
    sp = np.zeros((4, M + 1), np.int64)
    F = T.reshape(T.size)
    A, b = TABLEAU
    initial_state(T, y, n, M, R, stages)
    s_now = 0.0
    row = 0
    path[0, 0] = 0.0
    for r in range(NS):
        path[0, 1 + r] = T[y + r, 0]
    record = nodes.shape[0] > 0
    if record:
        _copy_state(T, y, nodes, 0)
    evals = 0
    nxt = 0  # next body point
    nseg = s_dep.shape[0]
    for g in range(nseg):
        nsteps = steps_of(tp, nominal, curved, g, max_step, bends[g])
        h = 1.0 / nsteps
        for step in range(nsteps):
            s_next = s_now + nominal[g] * h
            last = g == nseg - 1 and step == nsteps - 1
            while nxt < points.shape[0] and (points[nxt] < s_next or last):
                sigma = step * h
                moving_length(T, lj, s_dep[g], -(1.0 - sigma), e_dep[g], -sigma,
                              points[nxt] - s_now)
                rk_step(T, F, A, b, y, yp, 1.0, g, tp, present, curved, M, R, stages, sp)
                evals += STAGES
                _copy_state(T, yp, Ypts, nxt)
                nxt += 1
            moving_length(T, lj, s_dep[g], -1.0, e_dep[g], 1.0, nominal[g])
            rk_step(T, F, A, b, y, y, h, g, tp, present, curved, M, R, stages, sp)
            evals += STAGES
            s_now = s_next
            if nominal[g] > 0.0:
                row += 1
                path[row, 0] = s_now
                for r in range(NS):
                    path[row, 1 + r] = T[y + r, 0]
                if record:
                    _copy_state(T, y, nodes, row)
    return y, evals, row + 1


@njit(cache=True, fastmath=FASTMATH)
def _copy_state(T, y, out, k):
    """``out[k] = T[y:y + NS]``: the jets of the state starting at row ``y``."""
    for r in range(out.shape[1]):
        for c in range(T.shape[1]):
            out[k, r, c] = T[y + r, c]


@njit(cache=True, fastmath=FASTMATH)
def work_rows(n):
    """Rows of the jet array ``T`` used by :func:`integrate`."""
    return 3 * n + 8 + 1 + (3 + STAGES) * state_size(n) + 10 + 3 * n


@njit(cache=True, fastmath=FASTMATH)
def boundary(T, y, tp, M, R):
    """Scaled boundary residual jets ``b`` (eq. boundary_definition), in 1/m.

    ``b_1 = (G J_1 u_1z - e3^T R^T L) / (G J_1)``, ``b_i = u_iz(s_e,i)`` and
    ``b_xy = (m_xy - (R^T L)_xy) / sum E I``. Uses the scratch rows after the state.
    """
    n = tp.shape[0]
    NC = T.shape[1]
    iuz = ITH + n - 1
    im = iuz + n
    iL = 2 * n + 3
    rtl = y + state_size(n)  # scratch: three rows after the tip state
    for col in range(3):
        jzero(T, rtl + col)
        for r in range(3):
            jfma(T, rtl + col, y + 3 * r + col, iL + r, 1.0, M, R)
    b = np.empty((n + 2, NC))
    gj1 = tp[0, 1]
    sum_ei = 0.0
    for i in range(n):
        sum_ei += tp[i, 0]
    for k in range(NC):
        b[0, k] = T[y + iuz, k] - T[rtl + 2, k] / gj1
        b[n, k] = (T[y + im, k] - T[rtl, k]) / sum_ei
        b[n + 1, k] = (T[y + im + 1, k] - T[rtl + 1, k]) / sum_ei
    for i in range(1, n):
        for k in range(NC):
            b[i, k] = T[y + iuz + i, k]
    return b


@njit(cache=True, fastmath=FASTMATH)
def input_jets(q, w, yu, S1, R):
    """Jet array ``T`` with the input jets ``X`` (values, first-order seeds ``S1``, zero
    second-order parts for the pairs of the first ``R`` directions) in its first rows and room
    for :func:`integrate`."""
    NX = q.shape[0] + 6 + yu.shape[0]
    M = S1.shape[1]
    T = np.zeros((work_rows(yu.shape[0] - 2), 1 + M + pair_count(M, R)))
    nq = q.shape[0]
    for r in range(nq):
        T[r, 0] = q[r]
    for r in range(6):
        T[nq + r, 0] = w[r]
    for r in range(yu.shape[0]):
        T[nq + 6 + r, 0] = yu[r]
    T[:NX, 1:1 + M] = S1
    return T


@njit(cache=True, fastmath=FASTMATH)
def path_rows(tp, q, w, max_step):
    """Rows needed by ``integrate``'s ``path`` output under the tip wrench ``w``."""
    _, _, present, curved, nominal = layout(tp, q)
    bends = load_curvatures(tp, present, nominal, w)
    rows = 1
    for g in range(nominal.shape[0]):
        if nominal[g] > 0.0:
            rows += steps_of(tp, nominal, curved, g, max_step, bends[g])
    return rows


@njit(cache=True, fastmath=FASTMATH)
def evaluate_nodes(tp, q, w, yu, S1, R, points, max_step, record):
    """One integration with inputs seeded by ``S1`` (first order) and second order for the
    pairs of the first ``R`` directions, body points at the ascending arc lengths ``points``:
    returns ``(Y_tip, b, Y_points, path, evals, nodes)``, ``nodes`` the jets at the grid
    nodes (one per row of ``path``) with ``record``, else empty."""
    n = tp.shape[0]
    M = S1.shape[1]
    T = input_jets(q, w, yu, S1, R)
    Ypts = np.zeros((points.shape[0], state_size(n), T.shape[1]))
    rows = path_rows(tp, q, w, max_step)
    path = np.empty((rows, 1 + state_size(n)))
    nodes = np.zeros((rows if record else 0, state_size(n), T.shape[1]))
    y, evals, used = integrate(tp, q, T, points, max_step, M, R, Ypts, path, nodes)
    b = boundary(T, y, tp, M, R)
    return T[y:y + state_size(n)].copy(), b, Ypts, path[:used], evals, nodes


@njit(cache=True, fastmath=FASTMATH)
def evaluate(tp, q, w, yu, S1, R, points, max_step):
    """:func:`evaluate_nodes` without the node jets: ``(Y_tip, b, Y_points, path, evals)``."""
    Y, b, Ypts, path, evals, _ = evaluate_nodes(tp, q, w, yu, S1, R, points, max_step, False)
    return Y, b, Ypts, path, evals


@njit(cache=True, fastmath=FASTMATH)
def unknown_seeds(n):
    """First-order seeds along the shooting unknowns ``y_u(0)`` only ((3n + 8) x (n + 2))."""
    S1 = np.zeros((3 * n + 8, n + 2))
    for k in range(n + 2):
        S1[2 * n + 6 + k, k] = 1.0
    return S1


@njit(cache=True, fastmath=FASTMATH)
def boundary_residual(tp, q, w, yu, S1, points, max_step, record):
    """Residual ``b``, ``B_u = d b / d y_u(0)``, max-norm and squared 2-norm (``inf`` on NaN),
    path, RHS evaluations and (with ``record``) the jets at the grid nodes
    (:func:`evaluate_nodes`)."""
    _, b, _, path, evals, nodes = evaluate_nodes(tp, q, w, yu, S1, 0, points, max_step, record)
    r, Bu, norm, sq = residual_norms(b)
    return r, Bu, norm, sq, path, evals, nodes


@njit(cache=True, fastmath=FASTMATH)
def residual_norms(b):
    """``(r, B, max-norm, squared 2-norm)`` of the boundary jets ``b``: ``r`` the values,
    ``B`` the first-order columns; both norms ``inf`` where an entry is NaN or inf."""
    r = b[:, 0].copy()
    Bu = b[:, 1:].copy()
    norm = 0.0
    sq = 0.0
    for k in range(r.shape[0]):
        a = abs(r[k])
        if not a <= 1e300:  # NaN or inf
            return r, Bu, np.inf, np.inf
        norm = max(norm, a)
        sq += a * a
    for i in range(Bu.shape[0]):
        for j in range(Bu.shape[1]):
            if not abs(Bu[i, j]) <= 1e300:
                return r, Bu, np.inf, np.inf
    return r, Bu, norm, sq


@njit(cache=True, fastmath=FASTMATH)
def newton(tp, q, w, yu0, max_step, tol, max_iter, max_halvings):
    """Damped Newton shooting with the exact residual Jacobian and an Armijo backtracking line
    search on ``|b|^2``.

    Returns ``(yu, residual, iterations, B_u, path, rhs_evaluations, converged, nodes)``; the
    residual is the max-norm of the scaled boundary residual (1/m), ``inf`` if NaN appeared;
    ``nodes`` are the jets along ``y_u(0)`` at the grid nodes of the last integration (the
    Jacobi fields of :mod:`ctrqp.mechanics.stability` at the solution).
    """
    S1 = unknown_seeds(tp.shape[0])
    points = np.zeros(0)
    yu = yu0.copy()
    r, Bu, norm, sq, path, evals, nodes = boundary_residual(tp, q, w, yu, S1, points, max_step,
                                                            True)
    total = evals
    it = 0
    if not norm < np.inf:
        return yu, norm, it, Bu, path, total, False, nodes
    while norm > tol and it < max_iter:
        it += 1
        delta = np.linalg.solve(Bu, -r)
        if not np.all(np.isfinite(delta)):
            return yu, norm, it, Bu, path, total, False, nodes
        t = 1.0
        accepted = False
        for _ in range(max_halvings + 1):
            trial = yu + t * delta
            r2, Bu2, norm2, sq2, path2, evals, nodes2 = boundary_residual(
                tp, q, w, trial, S1, points, max_step, True)
            total += evals
            if sq2 <= (1.0 - 1e-4 * t) * sq or norm2 <= tol:
                yu = trial
                r = r2
                Bu = Bu2
                norm = norm2
                sq = sq2
                path = path2
                nodes = nodes2
                accepted = True
                break
            t *= 0.5
        if not accepted:
            return yu, norm, it, Bu, path, total, False, nodes
    return yu, norm, it, Bu, path, total, norm <= tol, nodes


CHORD_RATE = 0.5
"""Least factor by which :func:`chord` must reduce the residual per iteration to go on."""


@njit(cache=True, fastmath=FASTMATH)
def chord(tp, q, w, yu0, B, max_step, tol, max_iter):
    """Quasi-Newton iterations ``y_u <- y_u - B^-1 b(y_u)`` with value-only integrations (a
    fraction of a Newton iteration's cost), starting from ``B`` (the boundary Jacobian of a
    neighbouring solution) and improving it by Broyden's update after every step,
    ``B += (db - B dy) dy^T / dy^T dy``, which keeps the convergence fast where the chord
    method (``B`` fixed) slows down. Gives up (``converged = False``) as soon as the residual
    does not fall by :data:`CHORD_RATE` per iteration. Returns ``(yu, residual, iterations,
    path, rhs_evaluations, converged)``; where they give up, ``yu`` and ``residual`` are those
    of the iterate with the least residual (``yu0`` and ``inf`` if none was finite), the
    start for Newton."""
    n = tp.shape[0]
    S0 = np.zeros((3 * n + 8, 0))
    points = np.zeros(0)
    yu = yu0.copy()
    best_yu = yu0.copy()
    Bk = B.copy()
    r_prev = np.zeros(n + 2)
    step = np.zeros(n + 2)
    total = 0
    prev = np.inf
    for it in range(max_iter + 1):
        _, b, _, path, evals = evaluate(tp, q, w, yu, S0, 0, points, max_step)
        total += evals
        r = b[:, 0].copy()
        norm = 0.0
        for k in range(r.shape[0]):
            a = abs(r[k])
            if not a <= 1e300:
                return best_yu, prev, it, path, total, False
            norm = max(norm, a)
        if norm <= tol:
            return yu, norm, it, path, total, True
        if not norm < CHORD_RATE * prev or it == max_iter:
            if norm < prev:
                return yu, norm, it, path, total, False
            return best_yu, prev, it, path, total, False
        best_yu = yu
        if it > 0:  # Broyden's update with the last step
            Bk += np.outer(r - r_prev - Bk @ step, step) / (step @ step)
        prev = norm
        step = -np.linalg.solve(Bk, r)
        r_prev = r
        yu = yu + step
    return yu, prev, max_iter, path, total, False
