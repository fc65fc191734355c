"""Twisted unloaded equilibria from the problem reduced to torsion alone
(:mod:`ctrqp.mechanics.torsion`): the tip frame and the Jacobi test without the full model.

With no load the reduced solution is the full model's equilibrium (to its discretisation,
the same grid and tableau), so a map of the tip frame needs only the reduced Newton and one
more reduced integration that carries the frame (:func:`ctrqp.mechanics.torsion.integrate`
with ``record``: on the segments with at most one curved tube the frame is a helix in closed
form, :func:`~ctrqp.mechanics.reduced_frame.helix`, elsewhere the tableau's). Its stability
needs no full integration either:

* the energy of the unloaded robot depends on the backbone frame only through the bending
  ``u_1xy``, which enters pointwise; a variation ``eta`` of the frame with ``eta(0) = 0``
  gives any bending variation (``eta' = d u - u x eta`` is solvable for any ``d u``), so the
  second variation is a quadratic form in ``(d u_1xy, d psi)`` whose ``d u_1xy`` block,
  ``sum E I_i`` per unit length, is positive definite. Minimising it out pointwise leaves the
  second variation of the reduced energy in the twist angles ``psi_i`` (the Schur
  complement), and a form and its Schur complement over a positive definite block have the
  same index (negative eigenvalues). So the full test of :mod:`ctrqp.mechanics.stability`
  and the same test of the reduced problem agree;
* the reduced test is that theorem with ``n`` coordinates: ``X`` the variations of the
  absolute twists ``psi_1 .. psi_n`` (frozen where a tube ends), ``P`` those of ``G J_i
  u_iz``, the columns along ``u_z(0)`` -- the tangent columns of the reduced integration --,
  the zeros of ``det X`` in ``(0, L)`` counted through the phase of ``det(X + iP)`` from grid
  node to grid node (:func:`~ctrqp.mechanics.conjugate.phase_steps`), plus the negative
  eigenvalues of ``P(L) X(L)^-1`` (free tip). Where a phase step between two nodes exceeds
  ``max_phase_step`` the count is not trusted (``-1``), and the caller takes the full test.

Tested against the full model: tip frames against ``robot.solve`` and the counts against
:func:`~ctrqp.mechanics.conjugate.jacobi_count`, stable and unstable rows alike.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ctrqp.mechanics import core, torsion
from ctrqp.mechanics.conjugate import eigen_angles, phase_steps, scales, wavenumber
from ctrqp.mechanics.state import first_order_twists

__all__ = ["RECORD_BELOW", "reduced_count", "stable_sweep", "twisted_rows"]

RECORD_BELOW = 1e-4
"""Residual (1/m) below which the reduced Newton integrates its next full step with the frame
and the Jacobi fields (:func:`ctrqp.mechanics.torsion.predict`): from there Newton usually
lands within the tolerance, and that integration is then the row's last."""


@njit(cache=True)
def reduced_count(tp, q, nodes, max_phase_step):
    """``(conjugate points, negative tip eigenvalues)`` of the reduced Jacobi test from the
    frames ``nodes`` of :func:`ctrqp.mechanics.torsion.integrate` (see the module notes);
    ``conjugate = -1`` where a phase step between nodes exceeds ``max_phase_step``."""
    n = tp.shape[0]
    length = q[1] + tp[0, 4]
    scale = scales(tp, wavenumber(tp, np.zeros(6), length))[2:]
    N = nodes.shape[0]
    X = np.empty((N - 1, n, n))
    P = np.empty((N - 1, n, n))
    for j in range(1, N):  # from the first node after the base, as the full test
        for i in range(n):
            for k in range(n):
                X[j - 1, i, k] = scale[i] * nodes[j, 0, i, k]
                P[j - 1, i, k] = nodes[j, 1, i, k] / scale[i]
    step = phase_steps(X, P)
    for v in step:
        if abs(v) > max_phase_step:
            return -1, 0
    start = eigen_angles(X[0], P[0])
    tip = eigen_angles(X[N - 2], P[N - 2])
    conjugate = round((tip.sum() - start.sum() - step.sum()) / (2.0 * math.pi))
    return conjugate, np.count_nonzero(tip < 0.0)


@njit(cache=True)
def _counted_stable(tp, q, nodes, max_phase_step):
    """Whether the reduced test of the Jacobi frames ``nodes`` finds no negative eigenvalue."""
    try:
        conjugate, negative = reduced_count(tp, q, nodes, max_phase_step)
    except Exception:  # a LAPACK failure on a degenerate frame
        return False
    return conjugate == 0 and negative == 0


@njit(cache=True)
def _stable(tp, q, uz, solved, max_step, max_phase_step, jacobian):
    """``(stable by the reduced test, x, frame)`` of the reduced solution ``uz``, from the
    arrays ``solved = (x, frame, nodes, recorded)`` of its Newton where they carry the frame
    (``recorded``), else from one more integration (with ``jacobian``, the columns along
    ``q`` too)."""
    x, F, nodes, recorded = solved
    if not recorded:
        x, F, nodes = torsion.integrate(tp, q, uz, max_step, True, jacobian)
    return _counted_stable(tp, q, nodes, max_phase_step), x, F


@njit(cache=True)
def stable_sweep(tp, q, uz, max_step, tol, max_iter, max_halvings, max_phase_step,
                 jacobian=False):
    """Stage 8 of a cold unloaded solve in the reduced problem: Newton (``max_iter``
    iterations, ``max_halvings`` halvings) from the starts ``u_1z(0) + du`` of
    :data:`~ctrqp.mechanics.torsion.SWEEP` around the unstable solution ``uz``; ``(u_z(0),
    found, x, frame)`` of the first the reduced test finds stable (``found`` false: none,
    and the arrays are empty; ``jacobian``: see :func:`_stable`)."""
    for du in torsion.SWEEP:
        start = uz.copy()
        start[0] += du
        try:
            u, ok, x, F, nodes, recorded = torsion.predict(tp, q, start, max_step, tol,
                                                           max_iter, max_halvings,
                                                           RECORD_BELOW, jacobian)
        except Exception:  # a singular B in numba's LAPACK call
            continue
        if ok:
            stable, x, F = _stable(tp, q, u, (x, F, nodes, recorded), max_step,
                                   max_phase_step, jacobian)
            if stable:
                return u, True, x, F
    return uz, False, np.zeros((0, 0)), np.zeros((0, 0))


@njit(cache=True)
def _jacobian(n, x, F):
    """``(J, Jp)``: the spatial Jacobian (eq. lemma) and ``dp/dq`` of the tip from the columns
    of a converged pass, with ``d u_z(0) / dq = -B^-1 db/dq`` (the conditions stay met)."""
    B = np.ascontiguousarray(x[n - 1:2 * n - 1, 1:1 + n])
    Bq = np.ascontiguousarray(x[n - 1:2 * n - 1, 1 + n:])
    dF = F[:, 1 + n:] + np.ascontiguousarray(F[:, 1:1 + n]) @ -np.linalg.solve(B, Bq)
    return first_order_twists(F[:, 0].copy(), dF)


@njit(cache=True)
def twisted_rows(tp, qs, todo, max_step, tol, max_iter, max_halvings, max_phase_step,
                 sweep_halvings, jacobian):
    """Tip frames (with ``jacobian`` also ``J`` and ``Jp``) of the twisted unloaded rows
    ``todo`` of ``qs`` whose reduced solution (:func:`ctrqp.mechanics.torsion.solve`,
    ``max_iter`` iterations, ``max_halvings`` halvings) the reduced test finds stable, or,
    where it is unstable, whose :func:`stable_sweep` (``sweep_halvings`` halvings) finds a
    stable one -- as a cold solve does: ``(done, tips (m x 3), rotations (m x 3 x 3), J (m x
    6 x 2n), Jp (m x 3 x 2n), residuals)``, ``done`` the rows computed (the others --
    untwisted, not solved, no stable reduced solution found, an untrusted count, with
    ``jacobian`` a segment of zero length -- are left zero, for the full model)."""
    m, n = qs.shape[0], tp.shape[0]
    done = np.zeros(m, np.bool_)
    tips = np.zeros((m, 3))
    rotations = np.zeros((m, 3, 3))
    J = np.zeros((m if jacobian else 0, 6, 2 * n))
    Jp = np.zeros((m if jacobian else 0, 3, 2 * n))
    residuals = np.zeros(m)
    for row in range(m):
        q = qs[row]
        if not todo[row] or (jacobian and np.min(core.layout(tp, q)[4]) <= 0.0):
            continue
        uz, ok, x, F, nodes, recorded = torsion.solve(tp, q, max_step, tol, max_iter,
                                                      max_halvings, RECORD_BELOW, jacobian)
        if not ok:
            continue
        stable, x, F = _stable(tp, q, uz, (x, F, nodes, recorded), max_step, max_phase_step,
                               jacobian)
        if not stable:
            uz, stable, x, F = stable_sweep(tp, q, uz, max_step, tol, max_iter,
                                            sweep_halvings, max_phase_step, jacobian)
        if not stable:
            continue
        if jacobian:
            try:
                J[row], Jp[row] = _jacobian(n, x, F)
            except Exception:  # a singular B
                continue
        res = 0.0
        for i in range(n):
            res = max(res, abs(x[n - 1 + i, 0]))
        for r in range(3):
            tips[row, r] = F[9 + r, 0]
            for c in range(3):
                rotations[row, r, c] = F[3 * r + c, 0]
        residuals[row] = res
        done[row] = True
    return done, tips, rotations, J, Jp, residuals
