"""What the reduced problem's integration (:func:`ctrqp.mechanics.torsion.integrate`) carries
besides the torsion: the twist angle ``psi_1`` of tube 1, the backbone frame ``[R
(row-major), p]`` (eq. ode_kinematics: ``R' = R u^``, ``p' = R e3`` with ``u = [u_1xy,
u_1z]``), the Jacobi frames of the reduced test at the grid nodes, and columns along the
joints ``q``.

Columns ``[value, d/du_z(0) (n), d/dq (2n)]``: the base conditions give the seeds
(``theta_i(0) = alpha_i - alpha_1 - beta_i u_iz(0) + beta_1 u_1z(0)``, ``psi_1(0) = alpha_1 -
beta_1 u_1z(0)``, ``R(0) = R_z(psi_1(0))``); on a segment of length ``l`` the right-hand side
is ``l f(x)``, so a ``beta`` that moves the segment's end (start) adds ``+f`` (``-f``) to its
column, as the full model's length jets do (:func:`ctrqp.mechanics.core.moving_length`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ctrqp.mechanics.jets import FASTMATH

__all__ = ["SERIES_BELOW", "add_length_terms", "constant_twist", "frame_rhs", "helix",
           "initial", "length_columns", "record_nodes"]

SERIES_BELOW = 0.1
"""Rotation angles (rad) below which :func:`constant_twist` takes its coefficients from their Taylor
series (to the angle^8 or angle^10 term: relative error below 1e-16), not from sin and cos."""


@njit(cache=True, fastmath=FASTMATH)
def initial(tp, q, uz, record, jacobian, tangent=True):
    """The reduced states at the base (rows ``[theta_2..theta_n, u_1z..u_nz]``, ``psi_1``
    with ``record``) and the frame (12 rows, its value only without ``jacobian``; none
    without ``record``), by column; without ``tangent`` (then neither ``record`` nor
    ``jacobian``) the value column alone."""
    n = tp.shape[0]
    nc = 1 + n + (2 * n if jacobian else 0) if tangent else 1
    x = np.zeros((2 * n if record else 2 * n - 1, nc))
    for i in range(n):
        x[n - 1 + i, 0] = uz[i]
        if tangent:
            x[n - 1 + i, 1 + i] = 1.0
    for i in range(1, n):
        x[i - 1, 0] = q[2 * i] - q[0] - q[2 * i + 1] * uz[i] + q[1] * uz[0]
        if tangent:
            x[i - 1, 1] = q[1]
            x[i - 1, 1 + i] = -q[2 * i + 1]
        if jacobian:
            a = 1 + n
            x[i - 1, a + 2 * i] = 1.0
            x[i - 1, a] = -1.0
            x[i - 1, a + 2 * i + 1] = -uz[i]
            x[i - 1, a + 1] = uz[0]
    F = np.zeros((12 if record else 0, nc if jacobian else 1))
    if record:
        psi = q[0] - q[1] * uz[0]
        x[2 * n - 1, 0] = psi
        x[2 * n - 1, 1] = -q[1]
        if jacobian:
            x[2 * n - 1, 1 + n] = 1.0
            x[2 * n - 1, 2 + n] = -uz[0]
        c, s = math.cos(psi), math.sin(psi)
        F[0, 0], F[1, 0], F[3, 0], F[4, 0], F[8, 0] = c, -s, s, c, 1.0
        for k in range(1, F.shape[1]):  # d R_z(psi) = [[-s, -c], [c, -s]] d psi
            d = x[2 * n - 1, k]
            F[0, k], F[1, k], F[3, k], F[4, k] = -s * d, -c * d, c * d, -s * d
    return x, F


@njit(cache=True, fastmath=FASTMATH)
def frame_rhs(length, wk, uz, F, out):
    """``out = length (R u^, R e3)`` of the frame ``F`` and its columns; the bending ``u_x,
    u_y`` of each column in ``wk[0], wk[1]`` (:func:`ctrqp.mechanics.torsion.integrate`'s
    scratch), the torsion ``u_1z`` in ``uz``."""
    for k in range(F.shape[1]):
        dx, dy, dz = wk[0, k], wk[1, k], uz[k]
        for r in range(3):
            a0, a1, a2 = F[3 * r, k], F[3 * r + 1, k], F[3 * r + 2, k]
            if k == 0:
                v0 = a1 * dz - a2 * dy
                v1 = a2 * dx - a0 * dz
                v2 = a0 * dy - a1 * dx
            else:  # d(a x u) = da x u + a x du
                b0, b1, b2 = F[3 * r, 0], F[3 * r + 1, 0], F[3 * r + 2, 0]
                ux, uy, u1z = wk[0, 0], wk[1, 0], uz[0]
                v0 = a1 * u1z - a2 * uy + b1 * dz - b2 * dy
                v1 = a2 * ux - a0 * u1z + b2 * dx - b0 * dz
                v2 = a0 * uy - a1 * ux + b0 * dy - b1 * dx
            out[3 * r, k] = length * v0
            out[3 * r + 1, k] = length * v1
            out[3 * r + 2, k] = length * v2
            out[9 + r, k] = length * a2


@njit(cache=True, fastmath=FASTMATH)
def length_columns(n, s_dep, e_dep, length, dl):
    """``dl[c] = (d l / d q_c) / l`` for the columns ``c`` of the joints of a segment of
    length ``l`` whose start (end) the ``beta`` of tube ``s_dep`` (``e_dep``) moves."""
    dl[:] = 0.0
    if e_dep >= 0:
        dl[1 + n + 2 * e_dep + 1] += 1.0 / length
    if s_dep >= 0:
        dl[1 + n + 2 * s_dep + 1] -= 1.0 / length


@njit(cache=True, fastmath=FASTMATH)
def add_length_terms(dl, out):
    """``out[:, c] += dl[c] out[:, 0]``: the moving segment length of the columns ``c``."""
    for c in range(dl.shape[0]):
        if dl[c] != 0.0:
            for r in range(out.shape[0]):
                out[r, c] += dl[c] * out[r, 0]


@njit(cache=True, fastmath=FASTMATH)
def record_nodes(tp, present, x, nodes, j):
    """Write the Jacobi frame of node ``j`` into ``nodes`` (``N x 2 x n x n``: ``X`` the
    variations of the twist angles ``psi_i``, ``P = G J_i`` times those of ``u_iz``, by column
    ``d/du_z(0)``); angles of tubes not ``present`` stay frozen at their last value."""
    n = tp.shape[0]
    for k in range(n):
        d1 = x[2 * n - 1, 1 + k]
        nodes[j, 0, 0, k] = d1
        for i in range(1, n):
            if present[i] or j == 0:
                nodes[j, 0, i, k] = x[i - 1, 1 + k] + d1
            else:
                nodes[j, 0, i, k] = nodes[j - 1, 0, i, k]
        for i in range(n):
            nodes[j, 1, i, k] = tp[i, 1] * x[n - 1 + i, 1 + k]


@njit(cache=True, fastmath=FASTMATH)
def _rotate_z(R, theta):
    """``R R_z(theta)`` (3 x 3)."""
    c, s = math.cos(theta), math.sin(theta)
    out = np.empty((3, 3))
    for r in range(3):
        out[r, 0] = c * R[r, 0] + s * R[r, 1]
        out[r, 1] = c * R[r, 1] - s * R[r, 0]
        out[r, 2] = R[r, 2]
    return out


@njit(cache=True, fastmath=FASTMATH)
def constant_twist(vx, vy, vz, length):
    """``(E, chord)`` of a frame moving with the constant body twist ``v = (vx, vy, vz)``
    (bending, torsion) over arc length ``length``: ``E = exp(length v^) = I + A v^ + B v^2``
    (Rodrigues' formula) and ``chord = int_0^length exp(sigma v^) e3 d sigma = length e3 + B
    v x e3 + C v x (v x e3)``, with ``A = sin(t)/k``, ``B = (1 - cos t)/k^2``, ``C = (t - sin
    t)/k^3`` of ``t = k length``, ``k = |v|`` (Taylor series below :data:`SERIES_BELOW`)."""
    k = math.sqrt(vx * vx + vy * vy + vz * vz)
    t = k * length
    if t < SERIES_BELOW:
        t2 = t * t
        A = length * (1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (
            1.0 - t2 / 72.0 * (1.0 - t2 / 110.0)))))
        B = length * length * (0.5 - t2 / 24.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0 * (
            1.0 - t2 / 90.0))))
        C = length ** 3 * (1.0 / 6.0 - t2 / 120.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0 * (
            1.0 - t2 / 110.0))))
    else:
        sn = math.sin(t)
        A, B, C = sn / k, (1.0 - math.cos(t)) / (k * k), (t - sn) / (k * k * k)
    k2 = k * k
    E = np.empty((3, 3))
    E[0, 0] = 1.0 + B * (vx * vx - k2)
    E[0, 1], E[0, 2] = -A * vz + B * vx * vy, A * vy + B * vx * vz
    E[1, 1] = 1.0 + B * (vy * vy - k2)
    E[1, 0], E[1, 2] = A * vz + B * vx * vy, -A * vx + B * vy * vz
    E[2, 2] = 1.0 + B * (vz * vz - k2)
    E[2, 0], E[2, 1] = -A * vy + B * vx * vz, A * vx + B * vy * vz
    chord = np.array([B * vy + C * vx * vz, -B * vx + C * vy * vz,
                      length - C * (vx * vx + vy * vy)])
    return E, chord


@njit(cache=True, fastmath=FASTMATH)
def helix(F, theta0, theta1, a, w, length):
    """Advance the frame value ``F[:, 0] = [R (row-major), p]`` of tube 1 along a segment of
    arc length ``length`` whose bending is ``a [cos theta, sin theta]`` in tube 1's frame, the
    angle ``theta`` of the curved tube going linearly from ``theta0`` to ``theta1``, that tube
    twisting at ``w``: in the curved tube's frame ``R_1 R_z(theta)`` the body twist ``v = (a,
    0, w)`` is constant, so ``R_i(l) = R_i(0) E``, ``p(l) = p(0) + R_i(0) chord``
    (:func:`constant_twist`) and ``R_1(l) = R_i(l) R_z(-theta1)``."""
    R = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            R[r, c] = F[3 * r + c, 0]
    Ri = _rotate_z(R, theta0)
    E, chord = constant_twist(a, 0.0, w, length)
    for r in range(3):
        F[9 + r, 0] += Ri[r, 0] * chord[0] + Ri[r, 1] * chord[1] + Ri[r, 2] * chord[2]
    end = _rotate_z(Ri @ E, -theta1)
    for r in range(3):
        for c in range(3):
            F[3 * r + c, 0] = end[r, c]
