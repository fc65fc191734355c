"""The right-hand side fused by hand (eqs. ode_kinematics, kinematics_relations, EV, DU).

:func:`rhs_values` computes the values ``L f(y)`` of the normalised right-hand side (see
:mod:`ctrqp.mechanics.core`) as scalars and keeps its intermediates (``u``, ``m_z``,
``L u``, ``R^T F``, ``sin / cos theta_i``, ``u_iy``) in scratch rows; :func:`rhs_tangent`
then propagates every other column of the jets: the linearised right-hand side (eq. EV for
the first-order columns, the linear part of eq. DU for the second-order ones) as a few long
passes over contiguous columns that the compiler vectorises, followed by the quadratic
terms of eq. DU from the first-order parts (:func:`~ctrqp.mechanics.jets.jquad` and
relatives). The length and force jets carry no second order and few first-order directions
(:func:`~ctrqp.mechanics.jets.jquad_sparse`).

Both compute exactly what the generic jet right-hand side :func:`ctrqp.mechanics.core.rhs`
does (tests), with one pass per row group instead of a loop per product and no work on the
pairs of directions a product cannot reach: measured per evaluation (three tubes, all
curved) 2.3 against 3.9 us for second order (12 directions, 57 pairs), 0.36 against 1.3 us for
first order along 17 directions.

Scratch rows from ``wk``: ``u_x, u_y, m_z, L u_x, L u_y, L u_z, (R^T F)_x, (R^T F)_y``, then
per tube ``i`` the row ``u_iy`` and the values ``sin theta_i``, ``cos theta_i`` (``8 + 3n``).
"""

from __future__ import annotations

import math

from numba import njit

from ctrqp.mechanics.jets import (
    FASTMATH,
    NRT,
    jquad2,
    jquad_cross,
    jquad_sparse,
    jquad_square,
    pair_count,
    sparsity,
)
from ctrqp.mechanics.state import IP, ITH, length_row, segment_stiffness


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def rhs(T, y, d, g, tp, present, curved, M, R, wk, sp):
    """``T[d:d+NS] = L f(T[y:y+NS])`` on segment ``g`` in jets along ``M`` directions with
    the pairs of the first ``R`` (``M = 0``: values only); specialised (constant ``M`` and
    ``R``) for the passes of a three-tube robot: the kinematics' first order along every
    input (17) and second order along the joints and the wrench (12, 6) or the joints alone
    (6, 6: ``hessians="J"``, a VMI stack's control step), and the shooting unknowns (5:
    Newton's iterations and the Jacobi test). With constant bounds the passes over the
    columns compile to straight vector code: the integration along the 5 unknowns with the
    grid nodes took 91-98 against 129 us per configuration (same bits)."""
    rhs_values(T, y, d, g, tp, present, curved, wk)
    if M == 0:
        return
    if tp.shape[0] == 3 and R == 6 and M == 12:
        rhs_tangent(T, y, d, g, tp, present, curved, 12, 6, wk, sp)
    elif tp.shape[0] == 3 and R == 0 and M == 17:
        rhs_tangent(T, y, d, g, tp, present, curved, 17, 0, wk, sp)
    elif tp.shape[0] == 3 and R == 6 and M == 6:
        rhs_tangent(T, y, d, g, tp, present, curved, 6, 6, wk, sp)
    elif tp.shape[0] == 3 and R == 0 and M == 5:
        rhs_tangent(T, y, d, g, tp, present, curved, 5, 0, wk, sp)
    else:
        rhs_tangent(T, y, d, g, tp, present, curved, M, R, wk, sp)


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def rhs_values(T, y, d, g, tp, present, curved, wk):
    """Column 0 of ``T[d:d+NS] = L f(T[y:y+NS])`` on segment ``g``, and the intermediates'
    values in column 0 of the scratch rows (module notes)."""
    n = tp.shape[0]
    lj = length_row(n)
    iF = 2 * n
    iuz = ITH + n - 1
    im = iuz + n
    invK = 1.0 / segment_stiffness(tp, present, g)
    L = T[lj, 0]
    mx = T[y + im, 0]
    my = T[y + im + 1, 0]
    uz1 = T[y + iuz, 0]
    # u_1xy = (m_xy + sum_i [c theta_i, s theta_i] E I_i kappa_i) / sum E I_i
    ux = invK * mx
    uy = invK * my
    if curved[g, 0]:
        ux += tp[0, 0] * tp[0, 2] * invK
    for i in range(1, n):
        if curved[g, i]:
            th = T[y + ITH + i - 1, 0]
            si = math.sin(th)
            ci = math.cos(th)
            T[wk + 9 + 3 * i, 0] = si
            T[wk + 10 + 3 * i, 0] = ci
            w = tp[i, 0] * tp[i, 2] * invK
            ux += w * ci
            uy += w * si
    # m_z^b = G sum J_i u_iz
    mz = 0.0
    for i in range(n):
        if present[g, i]:
            mz += tp[i, 1] * T[y + iuz + i, 0]
    # u_iz' = -kappa_i E I_i / (G J_i) u_iy,  u_iy = [-s theta_i, c theta_i] u_1xy
    for i in range(n):
        if curved[g, i]:
            if i == 0:
                uiy = uy
            else:
                uiy = T[wk + 10 + 3 * i, 0] * uy - T[wk + 9 + 3 * i, 0] * ux
            T[wk + 8 + 3 * i, 0] = uiy
            T[d + iuz + i, 0] = -tp[i, 2] * tp[i, 0] / tp[i, 1] * L * uiy
        else:
            T[d + iuz + i, 0] = 0.0
    # theta_i' = u_iz - u_1z
    for i in range(1, n):
        T[d + ITH + i - 1, 0] = L * (T[y + iuz + i, 0] - uz1) if present[g, i] else 0.0
    # R' = R (L u)^, p' = L R e3, m_xy' = (-u^ m - e3^ R^T F)_xy
    uxL = L * ux
    uyL = L * uy
    uzL = L * uz1
    rtfx = 0.0
    rtfy = 0.0
    for r in range(3):
        R0 = T[y + 3 * r, 0]
        R1 = T[y + 3 * r + 1, 0]
        R2 = T[y + 3 * r + 2, 0]
        T[d + 3 * r, 0] = R1 * uzL - R2 * uyL
        T[d + 3 * r + 1, 0] = R2 * uxL - R0 * uzL
        T[d + 3 * r + 2, 0] = R0 * uyL - R1 * uxL
        T[d + IP + r, 0] = L * R2
        rtfx += R0 * T[iF + r, 0]
        rtfy += R1 * T[iF + r, 0]
    T[d + im, 0] = uzL * my - uyL * mz + L * rtfy
    T[d + im + 1, 0] = uxL * mz - uzL * mx - L * rtfx
    T[wk, 0] = ux
    T[wk + 1, 0] = uy
    T[wk + 2, 0] = mz
    T[wk + 3, 0] = uxL
    T[wk + 4, 0] = uyL
    T[wk + 5, 0] = uzL
    T[wk + 6, 0] = rtfx
    T[wk + 7, 0] = rtfy


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT, inline="always")
def rhs_tangent(T, y, d, g, tp, present, curved, M, R, wk, sp):
    """Columns ``1 ..`` of ``T[d:d+NS] = L f(T[y:y+NS])`` after :func:`rhs_values`: first
    order along ``M`` directions and second order for the pairs of the first ``R`` (see
    :mod:`ctrqp.mechanics.jets`); ``sp`` (4 x (M + 1) integers) is scratch for the sparsity
    of the length and force jets. ``T`` has ``1 + M + pair_count(M, R)`` columns.

    Inlined where it is called (see :func:`rhs`), so that the compiler can specialise it for
    constant ``M`` and ``R``: with constant loop bounds the short pair loops run about twice
    as fast."""
    n = tp.shape[0]
    NC = 1 + M + pair_count(M, R)
    lj = length_row(n)
    iF = 2 * n
    iuz = ITH + n - 1
    im = iuz + n
    MX, MY, UZ1 = y + im, y + im + 1, y + iuz
    UX, UY, MZ, ULX, ULY, ULZ, RX, RY = wk, wk + 1, wk + 2, wk + 3, wk + 4, wk + 5, wk + 6, wk + 7
    invK = 1.0 / segment_stiffness(tp, present, g)
    L0 = T[lj, 0]
    ux, uy, mz = T[UX, 0], T[UY, 0], T[MZ, 0]
    uxL, uyL, uzL = T[ULX, 0], T[ULY, 0], T[ULZ, 0]
    rtfx, rtfy = T[RX, 0], T[RY, 0]
    mx0, my0, uz10 = T[MX, 0], T[MY, 0], T[UZ1, 0]
    quad = R > 0
    if quad:
        sparsity(T, lj, M, sp, 0)
        for r in range(3):
            sparsity(T, iF + r, M, sp, 1 + r)
    # u_1xy
    for k in range(1, NC):
        T[UX, k] = invK * T[MX, k]
        T[UY, k] = invK * T[MY, k]
    for i in range(1, n):
        if curved[g, i]:
            th = y + ITH + i - 1
            w = tp[i, 0] * tp[i, 2] * invK
            si, ci = T[wk + 9 + 3 * i, 0], T[wk + 10 + 3 * i, 0]
            a, b = w * si, w * ci
            for k in range(1, NC):
                T[UX, k] -= a * T[th, k]
                T[UY, k] += b * T[th, k]
            if quad:
                jquad_square(T, UX, th, -b, M, R)
                jquad_square(T, UY, th, -a, M, R)
    # m_z (linear)
    for k in range(1, NC):
        T[MZ, k] = tp[0, 1] * T[UZ1, k]
    for i in range(1, n):
        if present[g, i]:
            for k in range(1, NC):
                T[MZ, k] += tp[i, 1] * T[y + iuz + i, k]
    # u_iz' = k_i L u_iy
    for i in range(n):
        row = d + iuz + i
        if not curved[g, i]:
            for k in range(1, NC):
                T[row, k] = 0.0
            continue
        ki = -tp[i, 2] * tp[i, 0] / tp[i, 1]
        U = UY
        if i > 0:
            U = wk + 8 + 3 * i
            th = y + ITH + i - 1
            si, ci = T[wk + 9 + 3 * i, 0], T[wk + 10 + 3 * i, 0]
            cu = -(ci * ux + si * uy)
            for k in range(1, NC):
                T[U, k] = ci * T[UY, k] - si * T[UX, k] + cu * T[th, k]
            if quad:
                jquad_square(T, U, th, -T[U, 0], M, R)
                jquad2(T, U, th, UX, -ci, th, UY, -si, M, R)
        uiy = T[U, 0]
        for k in range(1, NC):
            T[row, k] = ki * (L0 * T[U, k] + T[lj, k] * uiy)
        if quad:
            jquad_sparse(T, row, lj, U, ki, M, R, sp, 0)
    # theta_i' = L (u_iz - u_1z)
    for i in range(1, n):
        row = d + ITH + i - 1
        if not present[g, i]:
            for k in range(1, NC):
                T[row, k] = 0.0
            continue
        uz = y + iuz + i
        dz = T[uz, 0] - uz10
        for k in range(1, NC):
            T[row, k] = L0 * (T[uz, k] - T[UZ1, k]) + T[lj, k] * dz
        if quad:
            jquad_sparse(T, row, lj, uz, 1.0, M, R, sp, 0)
            jquad_sparse(T, row, lj, UZ1, -1.0, M, R, sp, 0)
    # L u
    for k in range(1, NC):
        lk = T[lj, k]
        T[ULX, k] = L0 * T[UX, k] + lk * ux
        T[ULY, k] = L0 * T[UY, k] + lk * uy
        T[ULZ, k] = L0 * T[UZ1, k] + lk * uz10
    if quad:
        jquad_sparse(T, ULX, lj, UX, 1.0, M, R, sp, 0)
        jquad_sparse(T, ULY, lj, UY, 1.0, M, R, sp, 0)
        jquad_sparse(T, ULZ, lj, UZ1, 1.0, M, R, sp, 0)
    # R' = R x (L u) row by row, p' = L R e3
    for r in range(3):
        a = y + 3 * r
        V0, V1, V2 = T[a, 0], T[a + 1, 0], T[a + 2, 0]
        o = d + 3 * r
        for k in range(1, NC):
            R0, R1, R2 = T[a, k], T[a + 1, k], T[a + 2, k]
            X, Y, Z = T[ULX, k], T[ULY, k], T[ULZ, k]
            T[o, k] = R1 * uzL + V1 * Z - R2 * uyL - V2 * Y
            T[o + 1, k] = R2 * uxL + V2 * X - R0 * uzL - V0 * Z
            T[o + 2, k] = R0 * uyL + V0 * Y - R1 * uxL - V1 * X
            T[d + IP + r, k] = L0 * R2 + T[lj, k] * V2
        if quad:
            jquad_cross(T, o, a, ULX, M, R)
            jquad_sparse(T, d + IP + r, lj, a + 2, 1.0, M, R, sp, 0)
    # R^T F (columns x, y of R)
    for col, out in ((0, RX), (1, RY)):
        c0, c1, c2 = y + col, y + 3 + col, y + 6 + col
        F0, F1, F2 = T[iF, 0], T[iF + 1, 0], T[iF + 2, 0]
        V0, V1, V2 = T[c0, 0], T[c1, 0], T[c2, 0]
        for k in range(1, NC):
            T[out, k] = (F0 * T[c0, k] + V0 * T[iF, k] + F1 * T[c1, k] + V1 * T[iF + 1, k]
                         + F2 * T[c2, k] + V2 * T[iF + 2, k])
        if quad:
            jquad_sparse(T, out, iF, c0, 1.0, M, R, sp, 1)
            jquad_sparse(T, out, iF + 1, c1, 1.0, M, R, sp, 2)
            jquad_sparse(T, out, iF + 2, c2, 1.0, M, R, sp, 3)
    # m_x' = u_z m_y - u_y m_z + (R^T F)_y,  m_y' = u_x m_z - u_z m_x - (R^T F)_x  (times L)
    dmx, dmy = d + im, d + im + 1
    for k in range(1, NC):
        lk = T[lj, k]
        T[dmx, k] = (T[ULZ, k] * my0 + uzL * T[MY, k] - T[ULY, k] * mz - uyL * T[MZ, k]
                     + L0 * T[RY, k] + lk * rtfy)
        T[dmy, k] = (T[ULX, k] * mz + uxL * T[MZ, k] - T[ULZ, k] * mx0 - uzL * T[MX, k]
                     - L0 * T[RX, k] - lk * rtfx)
    if quad:
        jquad2(T, dmx, ULZ, MY, 1.0, ULY, MZ, -1.0, M, R)
        jquad_sparse(T, dmx, lj, RY, 1.0, M, R, sp, 0)
        jquad2(T, dmy, ULX, MZ, 1.0, ULZ, MX, -1.0, M, R)
        jquad_sparse(T, dmy, lj, RX, -1.0, M, R, sp, 0)
