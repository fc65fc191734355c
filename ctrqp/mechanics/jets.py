"""Truncated second-order Taylor arithmetic ("jets") for the numba core.

A jet is one row ``T[r]`` of a 2-D float array ``T`` with ``1 + M + P`` columns: ``T[r, 0]``
is the value, ``T[r, 1 + k]`` the first derivative along direction ``k`` (``k < M``) and the
last ``P`` columns the second derivatives along the direction pairs ``(a, b)`` with
``a < R`` and ``a <= b < M``, row-major (see :func:`pair_count`): the triangle rows of the
first ``R`` directions, so that the inner loops run over contiguous memory.
Propagating the Cosserat right-hand side through jets is the paper's derivative propagation
(eqs. EV and DU): the first-order parts obey eq. EV, the second-order parts eq. DU, and since
every quantity is a jet -- segment lengths included -- the transition conditions
(eq. transition) follow from the chain rule exactly.

Each product is a long contiguous pass over all columns (value, first and the linear part
of the second order) followed by the quadratic part of the second order. Routines take the
array and row indices (numba array views cost an atomic reference count
each, which dominated the run time), write into row ``o`` and never allocate. ``o`` must
differ from the operand rows.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

NRT = False
"""Numba runtime for the kernels that allocate nothing (``_nrt=False``): with the runtime,
every call of an njit function counts the references of its array arguments (an atomic
``NRT_incref`` and ``NRT_decref`` per array), which took up to two thirds of the time of a
right-hand-side evaluation; without it a call costs what a C call does."""

FASTMATH: set[str] = set()
"""No fast-math flags at all: strict IEEE arithmetic, so that results are bit-for-bit the
same whatever numba inlines or loads from its cache (with multiply-add contraction a fresh
compile and a cached one differed by ~1e-16 per operation, 1e-11 after a closed-loop run),
and NaN / inf checks stay valid."""


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def pair_count(M, R):
    """Number of second-order pairs ``(a, b)``, ``a < R``, ``a <= b < M``."""
    return R * M - R * (R - 1) // 2


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jquad(T, o, a, b, c, M, R):
    """Quadratic part of a product: ``T[o, (i, j)] += c (a_i b_j + b_i a_j)`` over the
    second-order pairs, from the first-order parts of ``T[a]`` and ``T[b]``."""
    col = 1 + M
    for i in range(R):
        ai = c * T[a, 1 + i]
        bi = c * T[b, 1 + i]
        for j in range(i + 1, M + 1):
            T[o, col] += ai * T[b, j] + bi * T[a, j]
            col += 1


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jquad2(T, o, a, b, c, a2, b2, c2, M, R):
    """:func:`jquad` of ``(a, b, c)`` then of ``(a2, b2, c2)`` into ``T[o]`` in one pass over
    the pairs (the same additions in the same order per pair)."""
    col = 1 + M
    for i in range(R):
        ai = c * T[a, 1 + i]
        bi = c * T[b, 1 + i]
        a2i = c2 * T[a2, 1 + i]
        b2i = c2 * T[b2, 1 + i]
        for j in range(i + 1, M + 1):
            t = T[o, col] + (ai * T[b, j] + bi * T[a, j])
            T[o, col] = t + (a2i * T[b2, j] + b2i * T[a2, j])
            col += 1


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jquad_square(T, o, a, c, M, R):
    """Quadratic part of ``c a^2 / 2``: ``T[o, (i, j)] += c a_i a_j``."""
    col = 1 + M
    for i in range(R):
        ai = c * T[a, 1 + i]
        for j in range(i + 1, M + 1):
            T[o, col] += ai * T[a, j]
            col += 1


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jquad_sparse(T, o, s, a, c, M, R, sp, row):
    """:func:`jquad` for a jet ``T[s]`` whose first derivatives vanish outside the directions
    in ``sp[row]`` (see :func:`sparsity`): only the pairs containing one of them change."""
    col = 1 + M
    for t in range(sp[row, 0]):
        dd = sp[row, 1 + t]
        sd = c * T[s, 1 + dd]
        if dd < R:  # pairs (dd, j), j >= dd: one run (unsigned offsets: no negative-index wrap)
            base = np.uint64(col + dd * M - (dd * (dd - 1)) // 2 - dd)
            for j in range(np.uint64(dd), np.uint64(M)):
                T[o, base + j] += sd * T[a, 1 + j]
        k = col + dd  # pairs (i, dd), i <= dd: column col + i M - i (i - 1) / 2 - i + dd
        for i in range(min(dd + 1, R)):
            T[o, k] += sd * T[a, 1 + i]
            k += M - 1 - i


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jquad_cross(T, o, a, b, M, R):
    """Quadratic part of ``T[o:o+3] = T[a:a+3] x T[b:b+3]``, in one pass over the pairs."""
    col = 1 + M
    for i in range(R):
        ai0, ai1, ai2 = T[a, 1 + i], T[a + 1, 1 + i], T[a + 2, 1 + i]
        bi0, bi1, bi2 = T[b, 1 + i], T[b + 1, 1 + i], T[b + 2, 1 + i]
        for j in range(i + 1, M + 1):
            aj0, aj1, aj2 = T[a, j], T[a + 1, j], T[a + 2, j]
            bj0, bj1, bj2 = T[b, j], T[b + 1, j], T[b + 2, j]
            T[o, col] += ai1 * bj2 + aj1 * bi2 - ai2 * bj1 - aj2 * bi1
            T[o + 1, col] += ai2 * bj0 + aj2 * bi0 - ai0 * bj2 - aj0 * bi2
            T[o + 2, col] += ai0 * bj1 + aj0 * bi1 - ai1 * bj0 - aj1 * bi0
            col += 1


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jmul(T, o, a, b, M, R):
    """``T[o] = T[a] * T[b]``."""
    a0 = T[a, 0]
    b0 = T[b, 0]
    for k in range(T.shape[1]):
        T[o, k] = a0 * T[b, k] + T[a, k] * b0
    T[o, 0] = a0 * b0
    jquad(T, o, a, b, 1.0, M, R)


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jfma(T, o, a, b, sign, M, R):
    """``T[o] += sign * T[a] * T[b]``."""
    a0 = sign * T[a, 0]
    b0 = sign * T[b, 0]
    for k in range(T.shape[1]):
        T[o, k] += a0 * T[b, k] + T[a, k] * b0
    T[o, 0] -= a0 * T[b, 0]
    jquad(T, o, a, b, sign, M, R)


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jcross(T, o, a, b, M, R):
    """``T[o:o+3] = T[a:a+3] x T[b:b+3]`` (three consecutive rows each), in one pass over the
    columns instead of six products."""
    A0, A1, A2 = T[a, 0], T[a + 1, 0], T[a + 2, 0]
    B0, B1, B2 = T[b, 0], T[b + 1, 0], T[b + 2, 0]
    for k in range(T.shape[1]):
        a0, a1, a2 = T[a, k], T[a + 1, k], T[a + 2, k]
        b0, b1, b2 = T[b, k], T[b + 1, k], T[b + 2, k]
        T[o, k] = A1 * b2 + a1 * B2 - A2 * b1 - a2 * B1
        T[o + 1, k] = A2 * b0 + a2 * B0 - A0 * b2 - a0 * B2
        T[o + 2, k] = A0 * b1 + a0 * B1 - A1 * b0 - a1 * B0
    T[o, 0] = A1 * B2 - A2 * B1
    T[o + 1, 0] = A2 * B0 - A0 * B2
    T[o + 2, 0] = A0 * B1 - A1 * B0
    jquad_cross(T, o, a, b, M, R)


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def sparsity(T, a, M, sp, row):
    """Record in ``sp[row]`` the directions where ``T[a]`` has a non-zero first derivative
    (``sp[row, 0]`` is their count), for :func:`jmul_sparse`."""
    count = 0
    for k in range(M):
        if T[a, 1 + k] != 0.0:
            count += 1
            sp[row, count] = k
    sp[row, 0] = count


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jmul_sparse(T, o, s, a, sign, accumulate, M, R, sp, row):
    """``T[o] = sign * T[s] * T[a]`` (``+=`` with ``accumulate``) for a jet ``T[s]`` with no
    second-order part whose first derivatives vanish outside the directions in ``sp[row]``
    (segment lengths depend on at most two ``beta``, a force component on itself): only the
    pairs that contain one of those directions are updated."""
    s0 = sign * T[s, 0]
    if accumulate:
        for k in range(T.shape[1]):
            T[o, k] += s0 * T[a, k]
    else:
        for k in range(T.shape[1]):
            T[o, k] = s0 * T[a, k]
    a0 = T[a, 0]
    for t in range(sp[row, 0]):
        dd = sp[row, 1 + t]
        T[o, 1 + dd] += sign * T[s, 1 + dd] * a0
    jquad_sparse(T, o, s, a, sign, M, R, sp, row)


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jsincos(T, so, co, a, M, R):
    """``T[so] = sin(T[a])``, ``T[co] = cos(T[a])``."""
    s0 = math.sin(T[a, 0])
    c0 = math.cos(T[a, 0])
    for k in range(T.shape[1]):
        T[so, k] = c0 * T[a, k]
        T[co, k] = -s0 * T[a, k]
    T[so, 0] = s0
    T[co, 0] = c0
    jquad_square(T, so, a, -s0, M, R)
    jquad_square(T, co, a, -c0, M, R)


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jaxpy(T, o, c, a):
    """``T[o] += c * T[a]`` for a scalar ``c``."""
    for k in range(T.shape[1]):
        T[o, k] += c * T[a, k]


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jscale(T, o, c, a):
    """``T[o] = c * T[a]`` for a scalar ``c`` (``o == a`` allowed)."""
    for k in range(T.shape[1]):
        T[o, k] = c * T[a, k]


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jsub(T, o, a, b):
    """``T[o] = T[a] - T[b]``."""
    for k in range(T.shape[1]):
        T[o, k] = T[a, k] - T[b, k]


@njit(cache=True, fastmath=FASTMATH, _nrt=NRT)
def jzero(T, o):
    """``T[o] = 0``."""
    for k in range(T.shape[1]):
        T[o, k] = 0.0
