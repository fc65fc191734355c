"""Truncated second-order Taylor arithmetic ("jets") for the numba core.

A jet is one row ``T[r]`` of a 2-D float array ``T`` with ``1 + M + P`` columns: ``T[r, 0]``
is the value, ``T[r, 1 + k]`` the first derivative along direction ``k`` (``k < M``) and
``T[r, 1 + M + p]`` the second derivative along the direction pair ``(pa[p], pb[p])``.
Propagating the Cosserat right-hand side through jets is the paper's derivative propagation
(eqs. EV and DU): the first-order parts obey eq. EV, the second-order parts eq. DU, and since
every quantity is a jet -- segment lengths included -- the transition conditions
(eq. transition) follow from the chain rule exactly.

Routines take the array and row indices (numba array views cost an atomic reference count
each, which dominated the run time), write into row ``o`` and never allocate. ``o`` must
differ from the operand rows.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def jmul(T, o, a, b, M, P, pa, pb):
    """``T[o] = T[a] * T[b]``."""
    a0 = T[a, 0]
    b0 = T[b, 0]
    T[o, 0] = a0 * b0
    for k in range(1, M + 1):
        T[o, k] = a0 * T[b, k] + T[a, k] * b0
    c = 1 + M
    for p in range(P):
        i = 1 + pa[p]
        j = 1 + pb[p]
        T[o, c + p] = (a0 * T[b, c + p] + T[a, c + p] * b0 + T[a, i] * T[b, j]
                       + T[a, j] * T[b, i])


@njit(cache=True)
def jfma(T, o, a, b, sign, M, P, pa, pb):
    """``T[o] += sign * T[a] * T[b]``."""
    a0 = T[a, 0]
    b0 = T[b, 0]
    T[o, 0] += sign * a0 * b0
    for k in range(1, M + 1):
        T[o, k] += sign * (a0 * T[b, k] + T[a, k] * b0)
    c = 1 + M
    for p in range(P):
        i = 1 + pa[p]
        j = 1 + pb[p]
        T[o, c + p] += sign * (a0 * T[b, c + p] + T[a, c + p] * b0 + T[a, i] * T[b, j]
                               + T[a, j] * T[b, i])


@njit(cache=True)
def jsincos(T, so, co, a, M, P, pa, pb):
    """``T[so] = sin(T[a])``, ``T[co] = cos(T[a])``."""
    s0 = math.sin(T[a, 0])
    c0 = math.cos(T[a, 0])
    T[so, 0] = s0
    T[co, 0] = c0
    for k in range(1, M + 1):
        T[so, k] = c0 * T[a, k]
        T[co, k] = -s0 * T[a, k]
    c = 1 + M
    for p in range(P):
        ai = T[a, 1 + pa[p]]
        aj = T[a, 1 + pb[p]]
        T[so, c + p] = c0 * T[a, c + p] - s0 * ai * aj
        T[co, c + p] = -s0 * T[a, c + p] - c0 * ai * aj


@njit(cache=True)
def jaxpy(T, o, c, a):
    """``T[o] += c * T[a]`` for a scalar ``c``."""
    for k in range(T.shape[1]):
        T[o, k] += c * T[a, k]


@njit(cache=True)
def jscale(T, o, c, a):
    """``T[o] = c * T[a]`` for a scalar ``c`` (``o == a`` allowed)."""
    for k in range(T.shape[1]):
        T[o, k] = c * T[a, k]


@njit(cache=True)
def jsub(T, o, a, b):
    """``T[o] = T[a] - T[b]``."""
    for k in range(T.shape[1]):
        T[o, k] = T[a, k] - T[b, k]


@njit(cache=True)
def jzero(T, o):
    """``T[o] = 0``."""
    for k in range(T.shape[1]):
        T[o, k] = 0.0
