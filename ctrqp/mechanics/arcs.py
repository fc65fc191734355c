"""Unloaded configurations that nothing twists -- no two curved sections overlap
(:func:`ctrqp.mechanics.torsion.twisted` false) -- in closed form: ``u_z = 0``, ``theta_i =
alpha_i - alpha_1``, and the backbone is a chain of circular arcs ``g(s_e,1) = R_z(alpha_1)
exp(l_1 xi_1^) ... exp(l_G xi_G^)``, each segment ``g`` of length ``l_g`` with the body twist
``xi_g = [e3; u_g]`` of its constant bending ``u_g = w_i [cos phi_i, sin phi_i, 0]`` (``w_i =
E I_i kappa_i / sum E I`` of its curved tube ``i``, ``phi_i = alpha_i - alpha_1``; zero where
no tube is curved). That equilibrium is the only one and it is stable: the energy reduced to
the twist angles is then ``sum_i G J_i / 2 int theta_i'^2 ds`` plus a constant, strictly
convex with the base angles fixed.

A small change of the joints keeps a configuration untwisted (each segment keeps at most one
curved tube), so the spatial Jacobian (eq. lemma) is the derivative of the chain
(:func:`untwisted_jacobians`): with ``A_g`` and ``B_g`` the frames at the start and the end of
segment ``g`` and ``zeta = [0; e3]``, a segment length contributes ``Ad_{A_g} xi_g`` per metre
(``d l_g / d beta_j`` is ``+1`` where ``beta_j`` moves its end, ``-1`` where it moves its
start), a rotation ``phi_i`` of a curved segment ``Ad_{A_g} zeta - Ad_{B_g} zeta``
(``E(phi) = R_z(phi) E(0) R_z(phi)^T``) and ``alpha_1`` also the base rotation ``zeta``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ctrqp.mechanics import core, torsion
from ctrqp.mechanics.jets import FASTMATH
from ctrqp.mechanics.reduced_frame import constant_twist

__all__ = ["torsion_free_arc", "untwisted_jacobians", "untwisted_poses"]


@njit(cache=True, fastmath=FASTMATH)
def torsion_free_arc(R, p, ux, uy, length):
    """Advance the frame ``(R, p)`` in place along an arc of constant bending ``(ux, uy, 0)``
    (body frame) and arc length ``length``: ``p += R chord``, ``R = R exp(length u^)``
    (:func:`~ctrqp.mechanics.reduced_frame.constant_twist`)."""
    E, chord = constant_twist(ux, uy, 0.0, length)
    for r in range(3):
        p[r] += R[r, 0] * chord[0] + R[r, 1] * chord[1] + R[r, 2] * chord[2]
    R[:] = R @ E


@njit(cache=True, fastmath=FASTMATH)
def _bending(tp, q, present, curved, g):
    """``(u_x, u_y, curved tube or -1)`` of segment ``g`` of an untwisted configuration."""
    K = 0.0
    for i in range(tp.shape[0]):
        if present[g, i]:
            K += tp[i, 0]
    for i in range(tp.shape[0]):
        if curved[g, i]:
            w = tp[i, 0] * tp[i, 2] / K
            return w * math.cos(q[2 * i] - q[0]), w * math.sin(q[2 * i] - q[0]), i
    return 0.0, 0.0, -1


@njit(cache=True, fastmath=FASTMATH)
def _add_adjoint(R, p, v, w, scale, out):
    """``out += scale Ad_(R, p) [v; w]`` (a twist ``[linear; angular]`` moved to the frame
    ``(R, p)``: ``[R v + p x R w; R w]``)."""
    rw = R @ w
    rv = R @ v
    out[0] += scale * (rv[0] + p[1] * rw[2] - p[2] * rw[1])
    out[1] += scale * (rv[1] + p[2] * rw[0] - p[0] * rw[2])
    out[2] += scale * (rv[2] + p[0] * rw[1] - p[1] * rw[0])
    for r in range(3):
        out[3 + r] += scale * rw[r]


@njit(cache=True, fastmath=FASTMATH)
def _chain(tp, q, R, p, J, Jp):
    """The tip frame ``(R, p)`` (written in place, from zero) of the untwisted configuration
    ``q`` and, where ``J`` has columns, its ``J`` and ``Jp`` (see the module notes); False
    (nothing written) where ``q`` twists."""
    s_dep, e_dep, present, curved, nominal = core.layout(tp, q)
    if torsion.twisted(curved):
        return False
    jacobian = J.shape[1] > 0
    zeta = np.array([0.0, 0.0, 1.0])  # also e3, the arcs' unit tangent
    none = np.zeros(3)
    c, s = math.cos(q[0]), math.sin(q[0])
    R[0, 0], R[0, 1], R[1, 0], R[1, 1], R[2, 2] = c, -s, s, c, 1.0
    if jacobian:
        J[5, 0] += 1.0  # alpha_1 turns the base frame about e3
    for g in range(nominal.shape[0]):
        ux, uy, tube = _bending(tp, q, present, curved, g)
        turn = np.zeros(6)
        if jacobian:
            length = np.zeros(6)
            _add_adjoint(R, p, zeta, np.array([ux, uy, 0.0]), 1.0, length)
            for j, sign in ((e_dep[g], 1.0), (s_dep[g], -1.0)):
                if j >= 0:
                    J[:, 2 * j + 1] += sign * length
            if tube > 0:
                _add_adjoint(R, p, none, zeta, 1.0, turn)
        torsion_free_arc(R, p, ux, uy, nominal[g])
        if jacobian and tube > 0:
            _add_adjoint(R, p, none, zeta, -1.0, turn)
            J[:, 2 * tube] += turn
            J[:, 0] -= turn
    for k in range(J.shape[1]):
        v, w = J[:3, k], J[3:, k]
        Jp[0, k] = v[0] + w[1] * p[2] - w[2] * p[1]
        Jp[1, k] = v[1] + w[2] * p[0] - w[0] * p[2]
        Jp[2, k] = v[2] + w[0] * p[1] - w[1] * p[0]
    return True


@njit(cache=True, fastmath=FASTMATH)
def untwisted_poses(tp, qs, todo):
    """Closed-form tip frames of the unloaded rows ``todo`` of ``qs`` that nothing twists
    (:func:`~ctrqp.mechanics.torsion.twisted` false): ``(done, tips (m x 3), rotations (m x 3
    x 3))``, ``done`` the rows computed (the others are left zero)."""
    m = qs.shape[0]
    done = np.zeros(m, np.bool_)
    tips = np.zeros((m, 3))
    rotations = np.zeros((m, 3, 3))
    J, Jp = np.zeros((6, 0)), np.zeros((3, 0))
    for row in range(m):
        if todo[row]:
            done[row] = _chain(tp, qs[row], rotations[row], tips[row], J, Jp)
    return done, tips, rotations


@njit(cache=True, fastmath=FASTMATH)
def untwisted_jacobians(tp, qs, todo):
    """Closed-form tip frames and spatial Jacobians (6 x 2n, eq. lemma) of the unloaded rows
    ``todo`` of ``qs`` that nothing twists (see the module notes): ``(done, tips (m x 3),
    rotations (m x 3 x 3), J (m x 6 x 2n), Jp (m x 3 x 2n))``, ``Jp = dp/dq`` (``p-dot = v +
    omega x p``), ``done`` the rows computed."""
    m, n = qs.shape[0], tp.shape[0]
    done = np.zeros(m, np.bool_)
    tips = np.zeros((m, 3))
    rotations = np.zeros((m, 3, 3))
    J = np.zeros((m, 6, 2 * n))
    Jp = np.zeros((m, 3, 2 * n))
    for row in range(m):
        if todo[row]:
            done[row] = _chain(tp, qs[row], rotations[row], tips[row], J[row], Jp[row])
    return done, tips, rotations, J, Jp
