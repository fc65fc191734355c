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

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ctrqp.mechanics import core
from ctrqp.mechanics.conjugate import (
    MAX_PHASE_STEP,
    ends_of,
    frames,
    jacobi_count,
    jacobi_count_at,
    scales,
    wavenumber,
)
from ctrqp.mechanics.shape import Shape

__all__ = ["Stability", "elastic_stability", "ends_of", "frames", "generalized_eigenvalues",
           "jacobi_count", "scales", "stability_gradient", "stability_of", "tube_ends",
           "wavenumber"]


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


def _scales(shape: Shape) -> np.ndarray:
    tp = shape.robot.tube_table
    return scales(tp, wavenumber(tp, shape.wrench, shape.length))


def tube_ends(robot, q: np.ndarray) -> np.ndarray:
    """:func:`ends_of` for ``robot``."""
    return ends_of(robot.tube_table, np.asarray(q, dtype=np.float64))


def _frames(shape: Shape, points: np.ndarray):
    robot = shape.robot
    return frames(robot.tube_table, shape.q, shape.wrench, shape.y_u0, robot.max_step,
                  np.asarray(points, dtype=np.float64), _scales(shape))


def elastic_stability(shape: Shape, *, samples: int | None = None,
                      max_phase_step: float = MAX_PHASE_STEP, fields: tuple = ()) -> Stability:
    """The Jacobi test of ``shape`` (see :class:`Stability` and the module notes): one
    first-order integration along ``y_u(0)``, its jets sampled at grid nodes about
    ``L / (SAMPLES - 1)`` apart and the tube ends, or with ``samples`` at that many evenly
    spaced arc lengths, refined where the phase of ``det W`` moves by more than
    ``max_phase_step`` (:func:`jacobi_count`). ``fields``: ``(s, nodes, column, B_u)`` of an
    integration at the solution that carried them (:meth:`Shape.with_fields`), used instead
    of a new one (grid nodes only)."""
    robot = shape.robot
    n = robot.n
    tp, q, w, yu = robot.tube_table, shape.q, shape.wrench, shape.y_u0
    if samples is not None and samples < 2:
        raise ValueError(f"samples must be at least 2 (the base and the tip), got {samples}")
    if fields and samples is None:
        out = jacobi_count_at(tp, q, w, yu, robot.max_step, max_phase_step, *fields)
    else:
        out = jacobi_count(tp, q, w, yu, robot.max_step, samples or 0, max_phase_step)
    conjugate, negative, det, X, P, mu, scale = out
    if np.any(shape.wrench[3:]):  # not conservative: S is not symmetric
        K = np.zeros((n + 2, n + 2))
        K[:3, :3] = 0.5 * np.array([[0.0, mu[2], -mu[1]], [-mu[2], 0.0, mu[0]],
                                    [mu[1], -mu[0], 0.0]]) / np.outer(scale[:3], scale[:3])
        lam = generalized_eigenvalues(P + K @ X, X)
        negative = int(np.count_nonzero(np.isfinite(lam) & (lam.real < 0.0)))
    return stability_of(int(conjugate), int(negative), float(det))


def generalized_eigenvalues(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """The eigenvalues ``lambda`` of ``A v = lambda B v`` (``inf`` where only ``B`` is
    singular along ``v``, NaN where both are): LAPACK's ``dggev`` called as
    :func:`scipy.linalg.eigvals` calls it (the workspace query, then the values alone), the
    same numbers without its wrappers, which took about 70 of its 80 us on the 5 x 5 tip
    matrices of the test."""
    if not (np.isfinite(A).all() and np.isfinite(B).all()):
        raise ValueError("generalized eigenvalues: the matrices must not contain infs or NaNs")
    ggev = _GGEV[0]
    lwork = int(ggev(A, B, lwork=-1)[-2][0].real)
    alphar, alphai, beta, _, _, _, info = ggev(A, B, 0, 0, lwork)
    if info != 0:
        raise np.linalg.LinAlgError(f"generalized eigenvalues: LAPACK dggev info = {info}")
    alpha = alphar + 1j * alphai
    lam = np.full(alpha.shape, np.inf, dtype=alpha.dtype)
    finite = beta != 0.0
    lam[finite] = alpha[finite] / beta[finite]
    lam[~finite & (alpha == 0.0)] = np.nan
    return lam


_GGEV = scipy.linalg.get_lapack_funcs(("ggev",), (np.zeros((1, 1)), np.zeros((1, 1))))
"""LAPACK's double-precision ``ggev`` (:func:`generalized_eigenvalues`)."""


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
