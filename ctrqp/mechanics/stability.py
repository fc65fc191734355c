"""Elastic stability of a solved equilibrium: the Jacobi (conjugate-point) test, the measure and
its q-gradient. The derivation is in ``docs/stability.md``; in short:

Without friction and under a conservative tip load the equilibria of eqs. ode_kinematics ..
boundary_definition are the critical points of the elastic energy plus the load potential,
and an equilibrium is stable when the second variation of that energy is positive definite.
The first-order jets along the shooting unknowns ``y_u(0)`` are the Jacobi fields (solutions of
the linearised equations) that meet the base conditions of eq. initial_cond, the straight
transmissions behind the constraint plane included. In canonical coordinates -- the body
rotation ``eta = (R^T dR)^vee`` of tube 1 and the absolute twists ``psi_i = d theta_i + eta_z``
of tubes 2..n (frozen where the tube ends), with momenta ``pi = d mu_1 - mu x eta / 2``
(``mu`` the total moment ``m^b``, ``d mu_1 = [d m_x, d m_y, G J_1 d u_1z]``) and
``p_i = G J_i d u_iz`` -- the ``n + 2`` fields span a Lagrangian plane ``(X(s), P(s))``:
``X^T P`` is symmetric. Then (the Morse index theorem, counted with multiplicity)

    index = #{s in (0, L): det X(s) = 0} + #{negative eigenvalues of S = B X(L)^-1}

where ``B = P(L) + K X(L)`` is the linearised tip condition (``B_u`` of eq. IVP_db up to a
positive row scaling; ``K = -[mu_L]^ / 2`` from a tip moment) and ``S`` the condensed tip
stiffness. The zeros of ``det X`` (conjugate points of the clamped problem) are counted through
the eigen-angles of the unitary ``W = (X + iP)(X - iP)^-1``, which cross ``-1`` only downward:
a double crossing (a round straight tube buckling in two planes at once) counts twice.

The measure is Gilbert et al.'s determinant generalised to loads and bending: the determinant
of the boundary Jacobian, ``det(B_u) (sum_i E I_i)^2``, which is 1 for straight torsion-free
tubes, vanishes exactly where equilibria bifurcate (simple or double) and is positive on
stable equilibria; on unstable ones the measure is ``-|det|``, so that it crosses zero at every
change of stability. A dead tip moment is not conservative: the same test then reads the
static (divergence) stability of the linearised problem, counting eigenvalues of ``S`` with a
negative real part.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numba import njit

from ctrqp.mechanics import core
from ctrqp.mechanics.shape import Shape

__all__ = ["Stability", "elastic_stability", "ends_of", "frames", "jacobi_count", "scales",
           "stability_gradient", "stability_of", "tube_ends", "wavenumber"]

MAX_PHASE_STEP = math.pi / 2
"""Default largest change of the phase of ``det W`` between two samples; larger steps are
subdivided (a crossing of ``-1`` would be missed only if the phase moved by more than
``2 pi`` minus this between samples)."""

SAMPLES = 24
"""Default arc-length samples of the first try (evenly spaced, plus the tube ends)."""

MAX_REFINEMENTS = 8
"""Subdivisions of the samples at most (each halves the offending intervals)."""

END_TOLERANCE = 1e-12
"""Arc length (m) within which a sample counts as a tube's end (where its twist freezes)."""


@dataclass(frozen=True)
class Stability:
    """The Jacobi test of one equilibrium (see the module notes).

    ``value``: the measure, ``det(B_u) (sum E I)^2`` on stable equilibria (1 for straight
    torsion-free tubes) and ``-|det(B_u)| (sum E I)^2`` otherwise; zero at bifurcations.
    ``index``: negative eigenvalues of the second variation (conjugate points counted with
    multiplicity); ``conjugate``: of them, the zeros of ``det X`` in ``(0, L)``; ``stable``:
    ``index == 0``. ``determinant``: ``det(B_u) (sum E I)^2`` with its sign.
    """

    value: float
    index: int
    conjugate: int
    determinant: float

    @property
    def stable(self) -> bool:
        """Whether the second variation is positive definite (no conjugate point)."""
        return self.index == 0


@njit(cache=True)
def wavenumber(tp, w, length):
    """The largest of the wavenumbers (1/m) of the robot's ``length``, of the tip load ``w``
    on tube 1 and of the torsion-bending coupling: the eigen-angles of ``W`` in the
    coordinates of :func:`scales` move by about ``2 omega`` per metre at most."""
    force = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    moment = math.sqrt(w[3] * w[3] + w[4] * w[4] + w[5] * w[5])
    omega = max(1.0 / length, math.sqrt(force / tp[0, 0]), moment / (2.0 * tp[0, 0]))
    for i in range(tp.shape[0]):
        omega = max(omega, tp[i, 2] * math.sqrt(tp[i, 0] / tp[i, 1]))
    return omega


@njit(cache=True)
def scales(tp, omega):
    """Symplectic scaling ``sqrt(stiffness omega)`` of the canonical coordinates
    ``[eta_x, eta_y, eta_z, psi_2..psi_n]`` with tube 1's stiffnesses (the smallest) and
    ``omega`` of :func:`wavenumber` (the count does not depend on it)."""
    n = tp.shape[0]
    out = np.empty(n + 2)
    out[0] = out[1] = math.sqrt(tp[0, 0] * omega)
    for i in range(n):
        out[2 + i] = math.sqrt(tp[i, 1] * omega)
    return out


def _scales(shape: Shape) -> np.ndarray:
    tp = shape.robot.tube_table
    return scales(tp, wavenumber(tp, shape.wrench, shape.length))


@njit(cache=True)
def ends_of(tp, q):
    """Arc lengths ``s_e,i`` where the tubes end, as the core's layout takes them (an outer
    tube never ends after an inner one)."""
    out = q[1::2] + tp[:, 4]
    for i in range(1, out.shape[0]):
        out[i] = min(out[i], out[i - 1])
    return out


def tube_ends(robot, q: np.ndarray) -> np.ndarray:
    """:func:`ends_of` for ``robot``."""
    return ends_of(robot.tube_table, np.asarray(q, dtype=np.float64))


@njit(cache=True)
def jacobi_frames(Yp, tp, s, ends, scale):
    """Canonical Jacobi frames at the samples ``s``: ``X`` (configuration) and ``P``
    (momenta), ``N x (n+2) x (n+2)``, from the first-order jets ``Yp`` along ``y_u(0)``
    (``N x NS x (1 + n + 2)``); rows ``[eta (3), psi_2..psi_n]`` and
    ``[pi (3), p_2..p_n]``, multiplied by ``scale`` and ``1 / scale``. Also returns the tip
    moment ``mu`` of the last sample."""
    N = Yp.shape[0]
    n = tp.shape[0]
    m = n + 2
    iuz = 12 + n - 1
    im = iuz + n
    X = np.zeros((N, m, m))
    P = np.zeros((N, m, m))
    frozen = np.zeros(n, np.bool_)
    mu = np.zeros(3)
    for j in range(N):
        mu[0] = Yp[j, im, 0]
        mu[1] = Yp[j, im + 1, 0]
        mu[2] = 0.0
        for i in range(n):
            if i == 0 or s[j] < ends[i]:
                mu[2] += tp[i, 1] * Yp[j, iuz + i, 0]
        for k in range(1, m + 1):
            e = np.zeros(3)  # vee(R^T dR)
            for r in range(3):
                e[0] += Yp[j, 3 * r + 2, 0] * Yp[j, 3 * r + 1, k]
                e[1] += Yp[j, 3 * r, 0] * Yp[j, 3 * r + 2, k]
                e[2] += Yp[j, 3 * r + 1, 0] * Yp[j, 3 * r, k]
            dmu = np.array([Yp[j, im, k], Yp[j, im + 1, k], tp[0, 1] * Yp[j, iuz, k]])
            cross = np.array([mu[1] * e[2] - mu[2] * e[1], mu[2] * e[0] - mu[0] * e[2],
                              mu[0] * e[1] - mu[1] * e[0]])
            for r in range(3):
                X[j, r, k - 1] = scale[r] * e[r]
                P[j, r, k - 1] = (dmu[r] - 0.5 * cross[r]) / scale[r]
            for i in range(1, n):
                if frozen[i]:
                    X[j, 2 + i, k - 1] = X[j - 1, 2 + i, k - 1]
                else:
                    X[j, 2 + i, k - 1] = scale[2 + i] * (Yp[j, 12 + i - 1, k] + e[2])
                P[j, 2 + i, k - 1] = tp[i, 1] * Yp[j, iuz + i, k] / scale[2 + i]
        for i in range(1, n):
            if s[j] >= ends[i] - END_TOLERANCE:
                frozen[i] = True
    return X, P, mu.copy()


@njit(cache=True)
def phase_steps(X, P):
    """Changes of the phase ``2 arg det(X + iP)`` of ``det W`` (the sum of its eigen-angles)
    between consecutive samples, each in ``(-pi, pi]``."""
    N = X.shape[0]
    out = np.empty(max(N - 1, 0))
    prev = 0.0
    for j in range(N):
        d = np.linalg.det(X[j] + 1j * P[j])
        phase = 2.0 * math.atan2(d.imag, d.real)
        if j > 0:
            out[j - 1] = (phase - prev + math.pi) % (2.0 * math.pi) - math.pi
        prev = phase
    return out


@njit(cache=True)
def eigen_angles(X, P):
    """Eigen-angles of the unitary ``W = (X + iP)(X - iP)^-1`` in ``(-pi, pi]``."""
    Z = X + 1j * P
    W = np.linalg.solve(np.ascontiguousarray(np.conj(Z).T), np.ascontiguousarray(Z.T)).T
    lam = np.linalg.eigvals(np.ascontiguousarray(W))
    out = np.empty(lam.shape[0])
    for k in range(lam.shape[0]):
        a = math.atan2(lam[k].imag, lam[k].real)
        out[k] = a + 2.0 * math.pi if a <= -math.pi else a
    return out


@njit(cache=True)
def frames(tp, q, w, yu, max_step, points, scale):
    """``(B_u, X, P, mu_L)``: one first-order integration along ``y_u(0)`` and its Jacobi
    frames (:func:`jacobi_frames`) at the ascending arc lengths ``points``."""
    _, b, Yp, _, _ = core.evaluate(tp, q, w, yu, core.unknown_seeds(tp.shape[0]), 0, points,
                                   max_step)
    X, P, mu = jacobi_frames(Yp, tp, points, ends_of(tp, q), scale)
    return b[:, 1:].copy(), X, P, mu


def _frames(shape: Shape, points: np.ndarray):
    robot = shape.robot
    return frames(robot.tube_table, shape.q, shape.wrench, shape.y_u0, robot.max_step,
                  np.asarray(points, dtype=np.float64), _scales(shape))


@njit(cache=True)
def jacobi_count(tp, q, w, yu, max_step, samples, max_phase_step):
    """The counts of the test at ``y_u(0) = yu``: frames at ``samples`` arc lengths (more
    under large loads: at least ``4 (n + 2) omega L / (3 pi)``, so that the ``n + 2`` angles
    moving at ``2 omega`` cannot alias a phase step of ``3 pi / 2``) and the tube ends, the
    intervals subdivided until the phase of ``det W`` moves by at most ``max_phase_step``
    between samples. Returns ``(conjugate points, negative tip angles (the negative
    eigenvalues of S where the load is conservative), det(B_u) (sum E I)^2, X(L), P(L),
    mu_L, scale)``."""
    n = tp.shape[0]
    length = q[1] + tp[0, 4]
    omega = wavenumber(tp, w, length)
    scale = scales(tp, omega)
    count = max(samples, math.ceil(4.0 * (n + 2) * omega * length / (3.0 * math.pi)))
    points = np.union1d(np.linspace(0.0, length, count), ends_of(tp, q))
    for _ in range(MAX_REFINEMENTS + 1):
        Bu, X, P, mu = frames(tp, q, w, yu, max_step, points, scale)
        step = phase_steps(X[1:], P[1:])
        big = np.flatnonzero(np.abs(step) > max_phase_step)
        if big.size == 0:
            break
        points = np.sort(np.concatenate((points, 0.5 * (points[1 + big] + points[2 + big]))))
    start = eigen_angles(X[1], P[1])
    tip = eigen_angles(X[-1], P[-1])
    conjugate = round((tip.sum() - start.sum() - step.sum()) / (2.0 * math.pi))
    det = np.linalg.det(Bu) * tp[:, 0].sum() ** 2
    return (conjugate, np.count_nonzero(tip < 0.0), det, X[-1].copy(), P[-1].copy(), mu,
            scale)


def elastic_stability(shape: Shape, *, samples: int = SAMPLES,
                      max_phase_step: float = MAX_PHASE_STEP) -> Stability:
    """The Jacobi test of ``shape`` (see :class:`Stability` and the module notes): one
    first-order integration along ``y_u(0)``, its jets sampled at ``samples`` arc lengths and
    the tube ends, refined where the phase of ``det W`` moves by more than
    ``max_phase_step`` (:func:`jacobi_count`)."""
    robot = shape.robot
    n = robot.n
    conjugate, negative, det, X, P, mu, scale = jacobi_count(
        robot.tube_table, shape.q, shape.wrench, shape.y_u0, robot.max_step, samples,
        max_phase_step)
    if np.any(shape.wrench[3:]):  # not conservative: S is not symmetric
        K = np.zeros((n + 2, n + 2))
        K[:3, :3] = 0.5 * np.array([[0.0, mu[2], -mu[1]], [-mu[2], 0.0, mu[0]],
                                    [mu[1], -mu[0], 0.0]]) / np.outer(scale[:3], scale[:3])
        lam = scipy.linalg.eigvals(P + K @ X, X)
        negative = int(np.count_nonzero(np.isfinite(lam) & (lam.real < 0.0)))
    return stability_of(int(conjugate), int(negative), float(det))


def stability_of(conjugate: int, negative: int, det: float) -> Stability:
    """The :class:`Stability` of the counts and the determinant of :func:`jacobi_count`."""
    index = conjugate + negative
    return Stability(value=det if index == 0 else -abs(det), index=index, conjugate=conjugate,
                     determinant=det)


def _pair_columns(nu: int, M: int) -> np.ndarray:
    """Columns (after the first-order ones) of the second-order pairs ``(j, c)`` of the first
    ``nu`` directions with all ``M``, as an ``nu x M`` table (symmetric in its first ``nu``
    columns), in the jets' row-major triangle order (:mod:`ctrqp.mechanics.jets`)."""
    a = np.minimum.outer(np.arange(nu), np.arange(M))
    c = np.maximum.outer(np.arange(nu), np.arange(M))
    return a * M - a * (a - 1) // 2 + (c - a)


def stability_gradient(shape: Shape) -> tuple[Stability, np.ndarray]:
    """The test of ``shape`` (:attr:`Shape.jacobi_test`, cached) and the q-gradient of its
    measure (2n,), by Jacobi's formula ``d det B_u = det B_u tr(B_u^-1 dB_u)`` with the total
    derivatives ``dB_u/dq_k = b''[e_j, e_qk] + b''[e_j, e_yl] dy_l/dq_k`` along the
    equilibrium, ``dy_u(0)/dq = -B_u^-1 B_q`` (eqs. IVP_boundary_constr, DU): one integration
    with second-order jets for the pairs of the ``n + 2`` shooting directions with themselves
    and the ``2 n`` joints. The gradient of ``log |measure|`` is ``tr(B_u^-1 dB_u)``."""
    robot = shape.robot
    n, nq = robot.n, robot.dof
    nu = n + 2
    M = nu + nq
    S1 = np.zeros((3 * n + 8, M))
    S1[nq + 6:, :nu] = np.eye(nu)
    S1[:nq, nu:] = np.eye(nq)
    _, b, _, _, _ = core.evaluate(robot.tube_table, shape.q, shape.wrench, shape.y_u0, S1, nu,
                                  np.zeros(0), robot.max_step)
    Bu = b[:, 1:1 + nu]
    Z = -np.linalg.solve(Bu, b[:, 1 + nu:1 + M])  # d y_u(0) / dq
    second = b[:, 1 + M:][:, _pair_columns(nu, M)]  # (n+2) x nu x M
    dB = second[:, :, nu:] + np.einsum("ijl,lk->ijk", second[:, :, :nu], Z)
    trace = np.einsum("ji,ijk->k", np.linalg.inv(Bu), dB)
    test = shape.jacobi_test
    return test, test.value * trace
