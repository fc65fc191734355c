"""Row layout of the numba core's jet array ``T`` (see :mod:`ctrqp.mechanics.core`).

Inputs ``x = [q (2n), F (3), L (3), y_u(0) (n + 2)]`` in rows ``0 .. 3n + 7`` (the paper's x,
eq. boundary_definition), the segment-length jet in row :func:`length_row`, then the state
blocks ``y`` (all jets), for ``n`` tubes::

    [R (9, row-major), p (3), theta_2..theta_n, u_1z..u_nz, m_x^b, m_y^b]

and the one per-segment sum of the tube table the kernels share (:func:`segment_stiffness`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ctrqp.mechanics.jets import FASTMATH

IP = 9
"""First state index of the position ``p``."""

ITH = 12
"""First state index of ``theta_2``."""


@njit(cache=True, fastmath=FASTMATH)
def state_size(n):
    """Number of state entries for ``n`` tubes."""
    return 13 + 2 * n


@njit(cache=True, fastmath=FASTMATH)
def length_row(n):
    """Row of the segment-length jet, after the ``3n + 8`` input rows."""
    return 3 * n + 8


@njit(cache=True, fastmath=FASTMATH)
def segment_stiffness(tp, present, g):
    """``sum E I`` over the tubes present on segment ``g`` (``tp[:, 0]`` is ``E I``)."""
    K = 0.0
    for i in range(tp.shape[0]):
        if present[g, i]:
            K += tp[i, 0]
    return K


@njit(cache=True)
def dot_rows(Y, ca, i, Yb, cb, j):
    """Row ``i`` of ``R_a`` times row ``j`` of ``R_b`` (rotations row-major in rows 0..8 of
    column ``ca`` of ``Y`` and ``cb`` of ``Yb``)."""
    return (Y[3 * i, ca] * Yb[3 * j, cb] + Y[3 * i + 1, ca] * Yb[3 * j + 1, cb]
            + Y[3 * i + 2, ca] * Yb[3 * j + 2, cb])


@njit(cache=True)
def omega(Y, ca, Yb, cb):
    """``vee(skew(R_a R_b^T))`` (a 3-tuple) with ``R_a`` from column ``ca`` of ``Y`` and
    ``R_b`` from column ``cb`` of ``Yb``."""
    return (0.5 * (dot_rows(Y, ca, 2, Yb, cb, 1) - dot_rows(Y, ca, 1, Yb, cb, 2)),
            0.5 * (dot_rows(Y, ca, 0, Yb, cb, 2) - dot_rows(Y, ca, 2, Yb, cb, 0)),
            0.5 * (dot_rows(Y, ca, 1, Yb, cb, 0) - dot_rows(Y, ca, 0, Yb, cb, 1)))


@njit(cache=True)
def first_order_twists(Y0, Yd):
    """Spatial twists ``[v, omega]`` (6 x K) and position derivatives (3 x K) of the first
    derivatives ``Yd`` (NS x K) of a state ``Y0`` (NS,): ``omega = (R_k R^T)^vee``,
    ``v = p_k - omega x p``."""
    K = Yd.shape[1]
    Y0c = np.empty((Y0.shape[0], 1))
    Y0c[:, 0] = Y0
    T = np.empty((6, K))
    P = np.empty((3, K))
    p = Y0[9:12]
    for k in range(K):
        om = omega(Yd, k, Y0c, 0)
        for i in range(3):
            P[i, k] = Yd[9 + i, k]
            T[3 + i, k] = om[i]
        T[0, k] = Yd[9, k] - (om[1] * p[2] - om[2] * p[1])
        T[1, k] = Yd[10, k] - (om[2] * p[0] - om[0] * p[2])
        T[2, k] = Yd[11, k] - (om[0] * p[1] - om[1] * p[0])
    return T, P
