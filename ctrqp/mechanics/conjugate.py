"""The conjugate-point count of the Jacobi test (:mod:`ctrqp.mechanics.stability` has the
derivation): the canonical frames ``(X, P)`` of the Jacobi fields, the phase of
``det(X + iP)`` along the arc length, the eigen-angles at the ends, and where to sample --
at the integrator's grid nodes, from the jets of an integration that carried the fields
(Newton's last one, or the kinematics' first-order pass), or at evenly spaced side steps
between the nodes where the grid is too coarse.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ctrqp.mechanics import core

__all__ = ["CAYLEY_ASYMMETRY", "END_TOLERANCE", "MAX_PHASE_STEP", "MAX_REFINEMENTS", "SAMPLES",
           "counts", "det_phase", "eigen_angles", "ends_of", "frames", "jacobi_count",
           "jacobi_count_at", "jacobi_frames", "node_count", "node_samples", "phase_steps",
           "sampling", "scales", "side_count", "wavenumber"]

MAX_PHASE_STEP = math.pi / 2
"""Default largest change of the phase of ``det W`` between two samples; larger steps are
subdivided (a crossing of ``-1`` would be missed only if the phase moved by more than
``2 pi`` minus this between samples)."""

SAMPLES = 24
"""Arc-length samples of the first try: grid nodes at most ``L / (SAMPLES - 1)`` apart (every
node where the grid is coarser) plus the tube ends; as many evenly spaced ones where the test
samples between the nodes."""

MAX_REFINEMENTS = 8
"""Subdivisions of the samples at most (each halves the offending intervals)."""

END_TOLERANCE = 1e-12
"""Arc length (m) within which a sample counts as a tube's end (where its twist freezes)."""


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


@njit(cache=True)
def ends_of(tp, q):
    """Arc lengths ``s_e,i`` where the tubes end, as the core's layout takes them (an outer
    tube never ends after an inner one)."""
    out = q[1::2] + tp[:, 4]
    for i in range(1, out.shape[0]):
        out[i] = min(out[i], out[i - 1])
    return out


@njit(cache=True)
def jacobi_frames(Yp, tp, s, ends, scale, column):
    """Canonical Jacobi frames at the samples ``s``: ``X`` (configuration) and ``P``
    (momenta), ``N x (n+2) x (n+2)``, from the jets ``Yp`` (``N x NS x columns``) whose
    columns ``column .. column + n + 1`` are the first-order parts along ``y_u(0)``; rows
    ``[eta (3), psi_2..psi_n]`` and ``[pi (3), p_2..p_n]``, multiplied by ``scale`` and
    ``1 / scale``. Also returns the tip moment ``mu`` of the last sample."""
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
            c = column + k - 1
            e0 = e1 = e2 = 0.0  # vee(R^T dR)
            for r in range(3):
                e0 += Yp[j, 3 * r + 2, 0] * Yp[j, 3 * r + 1, c]
                e1 += Yp[j, 3 * r, 0] * Yp[j, 3 * r + 2, c]
                e2 += Yp[j, 3 * r + 1, 0] * Yp[j, 3 * r, c]
            X[j, 0, k - 1] = scale[0] * e0
            X[j, 1, k - 1] = scale[1] * e1
            X[j, 2, k - 1] = scale[2] * e2
            P[j, 0, k - 1] = (Yp[j, im, c] - 0.5 * (mu[1] * e2 - mu[2] * e1)) / scale[0]
            P[j, 1, k - 1] = (Yp[j, im + 1, c] - 0.5 * (mu[2] * e0 - mu[0] * e2)) / scale[1]
            P[j, 2, k - 1] = (tp[0, 1] * Yp[j, iuz, c] - 0.5 * (mu[0] * e1 - mu[1] * e0)
                              ) / scale[2]
            for i in range(1, n):
                if frozen[i]:
                    X[j, 2 + i, k - 1] = X[j - 1, 2 + i, k - 1]
                else:
                    X[j, 2 + i, k - 1] = scale[2 + i] * (Yp[j, 12 + i - 1, c] + e2)
                P[j, 2 + i, k - 1] = tp[i, 1] * Yp[j, iuz + i, c] / scale[2 + i]
        for i in range(1, n):
            if s[j] >= ends[i] - END_TOLERANCE:
                frozen[i] = True
    return X, P, mu.copy()


@njit(cache=True)
def det_phase(X, P):
    """``arg det(X + iP)`` in ``(-pi, pi]``, by Gaussian elimination with partial pivoting
    (the pivots' product, its sign flipped at each row swap; faster than a LAPACK call for
    these small matrices)."""
    m = X.shape[0]
    Z = np.empty((m, m), np.complex128)
    for r in range(m):
        for c in range(m):
            Z[r, c] = complex(X[r, c], P[r, c])
    d = complex(1.0, 0.0)
    for k in range(m):
        pivot = k
        size = abs(Z[k, k].real) + abs(Z[k, k].imag)
        for r in range(k + 1, m):
            other = abs(Z[r, k].real) + abs(Z[r, k].imag)
            if other > size:
                pivot, size = r, other
        if pivot != k:
            d = -d
            for c in range(k, m):
                Z[k, c], Z[pivot, c] = Z[pivot, c], Z[k, c]
        if size == 0.0:
            return 0.0  # singular: no phase (a zero of det(X + iP) does not occur)
        p = Z[k, k]
        d *= p / (abs(p.real) + abs(p.imag))  # unit-ish factors: no overflow
        for r in range(k + 1, m):
            f = Z[r, k] / p
            for c in range(k + 1, m):
                Z[r, c] -= f * Z[k, c]
    return math.atan2(d.imag, d.real)


@njit(cache=True)
def phase_steps(X, P):
    """Changes of the phase ``2 arg det(X + iP)`` of ``det W`` (the sum of its eigen-angles)
    between consecutive samples, each in ``(-pi, pi]``."""
    N = X.shape[0]
    out = np.empty(max(N - 1, 0))
    prev = 0.0
    for j in range(N):
        phase = 2.0 * det_phase(X[j], P[j])
        if j > 0:
            out[j - 1] = (phase - prev + math.pi) % (2.0 * math.pi) - math.pi
        prev = phase
    return out


CAYLEY_ASYMMETRY = 1e-6
"""Largest relative asymmetry of ``S = P X^-1`` (symmetric on a Lagrangian plane up to the
integration error) at which :func:`eigen_angles` reads the angles from it."""


@njit(cache=True)
def eigen_angles(X, P):
    """Eigen-angles of the unitary ``W = (X + iP)(X - iP)^-1`` in ``(-pi, pi]``. Where ``X``
    is invertible, ``W = (I + iS)(I - iS)^-1`` with the symmetric ``S = P X^-1`` (the Cayley
    transform), so the angles are ``2 atan(sigma)`` of the eigenvalues ``sigma`` of ``S``;
    where ``S`` is not symmetric to :data:`CAYLEY_ASYMMETRY` (``X`` near singular), the
    eigenvalues of ``W`` itself."""
    m = X.shape[0]
    try:
        S = np.linalg.solve(np.ascontiguousarray(X.T), np.ascontiguousarray(P.T)).T
    except Exception:  # X exactly singular
        S = np.full((m, m), np.nan)
    asym = 0.0
    size = 0.0
    for r in range(m):
        for c in range(m):
            asym = max(asym, abs(S[r, c] - S[c, r]))
            size = max(size, abs(S[r, c]))
    if np.all(np.isfinite(S)) and asym <= CAYLEY_ASYMMETRY * size:
        sigma = np.linalg.eigvalsh(0.5 * (S + S.T))
        out = np.empty(m)
        for k in range(m):
            out[k] = 2.0 * math.atan(sigma[k])
        return out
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
    X, P, mu = jacobi_frames(Yp, tp, points, ends_of(tp, q), scale, 1)
    return b[:, 1:].copy(), X, P, mu


@njit(cache=True)
def sampling(tp, q, w, samples):
    """``(length, scale, count, limit)``: the robot's length, the scaling of :func:`scales`,
    the number of evenly spaced samples of the first try -- ``samples``, more under large
    loads -- and the widest spacing of samples, ``3 pi / (4 (n + 2) omega)``, at which the
    ``n + 2`` angles moving at ``2 omega`` cannot alias a phase step of ``3 pi / 2``."""
    n = tp.shape[0]
    length = q[1] + tp[0, 4]
    omega = wavenumber(tp, w, length)
    limit = 3.0 * math.pi / (4.0 * (n + 2) * omega)
    count = max(samples, math.ceil(length / limit))
    return length, scales(tp, omega), count, limit


@njit(cache=True)
def counts(tp, Bu, X, P, step, mu, scale):
    """The results of :func:`jacobi_count` from the frames ``X, P`` of the samples (the
    first at ``s = 0``) and the phase steps ``step`` between them from the second on."""
    start = eigen_angles(X[1], P[1])
    tip = eigen_angles(X[-1], P[-1])
    conjugate = round((tip.sum() - start.sum() - step.sum()) / (2.0 * math.pi))
    det = np.linalg.det(Bu) * tp[:, 0].sum() ** 2
    return (conjugate, np.count_nonzero(tip < 0.0), det, X[-1].copy(), P[-1].copy(), mu,
            scale)


@njit(cache=True)
def node_samples(s, ends, spacing, limit):
    """The grid nodes (indices into the ascending arc lengths ``s``) to sample: the base, the
    tube ends, the tip, and between them the fewest nodes that keep consecutive samples at most
    ``spacing`` apart (every node where the grid is coarser). Empty where two neighbouring
    nodes are more than ``limit`` apart or a tube end is not a node."""
    N = s.shape[0]
    keep = np.zeros(N, np.bool_)
    keep[0] = keep[N - 1] = True
    for e in ends:
        j = np.searchsorted(s, e - END_TOLERANCE)
        if j >= N or abs(s[j] - e) > END_TOLERANCE:
            return np.zeros(0, np.int64)
        keep[j] = True
    last = 0
    for j in range(1, N):
        if s[j] - s[j - 1] > limit:
            return np.zeros(0, np.int64)
        if keep[j] or (j + 1 < N and s[j + 1] - s[last] > spacing):
            keep[j] = True
            last = j
    return np.flatnonzero(keep)


@njit(cache=True)
def node_count(tp, q, w, s, nodes, column, Bu, max_phase_step):
    """The results of :func:`jacobi_count` from the Jacobi fields of an integration at the
    solution, sampled at its grid nodes: ``nodes`` the jets at the arc lengths ``s`` (the
    fields in the columns ``column .. column + n + 1``), ``Bu`` its boundary Jacobian. The
    samples are nodes (:func:`node_samples`), subdivided by their middle node where the
    phase of ``det W`` moves by more than ``max_phase_step``. Returns ``conjugate = -1`` where
    the grid is too coarse for that (the caller then samples between nodes)."""
    length, scale, count, limit = sampling(tp, q, w, SAMPLES)
    ends = ends_of(tp, q)
    keep = node_samples(s, ends, length / (count - 1), limit)
    m = tp.shape[0] + 2
    coarse = (-1, 0, 0.0, np.zeros((m, m)), np.zeros((m, m)), np.zeros(3), scale)
    if keep.size == 0:
        return coarse
    for _ in range(MAX_REFINEMENTS + 1):
        X, P, mu = jacobi_frames(nodes[keep], tp, s[keep], ends, scale, column)
        step = phase_steps(X[1:], P[1:])
        big = np.flatnonzero(np.abs(step) > max_phase_step)
        if big.size == 0:
            break
        a, b = keep[1 + big], keep[2 + big]
        if np.any(b - a < 2):
            return coarse
        keep = np.sort(np.concatenate((keep, (a + b) // 2)))
    return counts(tp, Bu, X, P, step, mu, scale)


@njit(cache=True)
def side_count(tp, q, w, yu, max_step, samples, max_phase_step):
    """The results of :func:`jacobi_count` from frames at evenly spaced arc lengths and the
    tube ends, reached by side steps from the grid (:func:`frames`), the intervals halved
    until the phase of ``det W`` moves by at most ``max_phase_step`` between samples."""
    length, scale, count, _ = sampling(tp, q, w, samples)
    points = np.union1d(np.linspace(0.0, length, count), ends_of(tp, q))
    for _ in range(MAX_REFINEMENTS + 1):
        Bu, X, P, mu = frames(tp, q, w, yu, max_step, points, scale)
        step = phase_steps(X[1:], P[1:])
        big = np.flatnonzero(np.abs(step) > max_phase_step)
        if big.size == 0:
            break
        points = np.sort(np.concatenate((points, 0.5 * (points[1 + big] + points[2 + big]))))
    return counts(tp, Bu, X, P, step, mu, scale)


@njit(cache=True)
def jacobi_count(tp, q, w, yu, max_step, samples, max_phase_step):
    """The counts of the test at ``y_u(0) = yu``: one first-order integration along
    ``y_u(0)``, sampled at its grid nodes (:func:`node_count`), or between them
    (:func:`side_count` with :data:`SAMPLES`) where the grid is too coarse for
    ``max_phase_step``; with ``samples > 0``, at ``samples`` evenly spaced arc lengths
    (:func:`side_count`). Returns ``(conjugate points, negative tip angles (the negative
    eigenvalues of S where the load is conservative), det(B_u) (sum E I)^2, X(L), P(L),
    mu_L, scale)``."""
    if samples > 0:
        return side_count(tp, q, w, yu, max_step, samples, max_phase_step)
    _, b, _, path, _, nodes = core.evaluate_nodes(tp, q, w, yu, core.unknown_seeds(tp.shape[0]),
                                                  0, np.zeros(0), max_step, True)
    return jacobi_count_at(tp, q, w, yu, max_step, max_phase_step,
                           np.ascontiguousarray(path[:, 0]), nodes, 1,
                           np.ascontiguousarray(b[:, 1:]))


@njit(cache=True)
def jacobi_count_at(tp, q, w, yu, max_step, max_phase_step, s, nodes, column, Bu):
    """:func:`jacobi_count` at the grid nodes with the Jacobi fields of an integration done
    already (:func:`node_count`)."""
    out = node_count(tp, q, w, s, nodes, column, Bu, max_phase_step)
    if out[0] >= 0:
        return out
    return side_count(tp, q, w, yu, max_step, SAMPLES, max_phase_step)
