"""Distance queries between backbones and obstacles.

* :class:`CloudQuery` -- the paper's point of interest (Section V-C): the backbone points
  matched to their nearest points of an obstacle cloud with a k-d tree; local minima of that
  distance along the backbone are the :class:`Contact` s. The paper's obstacle rows and the
  recorded oriented VMI use this one implementation.
* :func:`clearance` -- the signed backbone-obstacle distance, and :func:`barrier_minima`
  (:func:`barrier_points` their arc lengths) -- its local minima along the backbone: where the
  obstacle barrier puts its rows.

All three search the backbone densified between the integrator's samples
(:func:`densified`: cubic Hermite interpolation of the positions with the exact tangents
``R e3`` at the samples, ``DENSIFY - 1`` points per interval), then refine each minimum found
on the neighbouring intervals at ``REFINE_SPACING`` (:func:`refined`). The interpolation's
error is of order ``h^4 kappa^3 / 384`` (below 1e-7 m at 9 mm steps and 20 1/m), the
spacing's on a distance ``d`` at most ``REFINE_SPACING^2 / (8 d)``, so the queries do not
depend on how coarse the integrator's steps are.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ctrqp.errors import SceneError
from ctrqp.scene.solids import Obstacle

__all__ = ["DENSIFY", "REFINE_SPACING", "CloudQuery", "Contact", "barrier_minima", "barrier_points",
           "clearance", "densified", "merged_cloud", "refined"]


def merged_cloud(obstacles: Sequence[Obstacle]) -> np.ndarray | None:
    """Every obstacle's surface points stacked (M x 3), or ``None`` without obstacles."""
    if not obstacles:
        return None
    return np.vstack([o.points for o in obstacles])


@dataclass(frozen=True)
class Contact:
    """A closest point pair between the backbone and an obstacle cloud.

    ``s`` is the arc length of the backbone point (between the integrator's samples in
    general, see :func:`refined`), ``position`` that point, ``obstacle_point`` its nearest
    obstacle point, ``distance`` their distance (m). ``k`` is the unit vector from the
    obstacle point to the robot point, ``tangent`` the backbone tangent ``R e3`` there and
    ``rho = (R e3) x k`` normalised (the zero vector when the tangent is parallel to ``k``).
    ``active`` means ``distance < threshold``.
    """

    s: float
    position: np.ndarray
    obstacle_point: np.ndarray
    distance: float
    k: np.ndarray
    tangent: np.ndarray
    rho: np.ndarray
    active: bool

    def rho_derivative(self, Jp: np.ndarray, Jw: np.ndarray) -> np.ndarray:
        """``d rho / dq`` (``3 x N``) from the position and angular-velocity Jacobians of the
        backbone point at :attr:`s` (``J_v`` and the lower rows of the spatial ``J``).

        ``rho = t x k / |t x k|`` turns as the robot moves: ``dt_j = omega_j x t`` and
        ``dk_j = (I - k k^T) J_v[:, j] / distance``, holding the arc length ``s`` and the
        obstacle point (both found by a search, piecewise constant between its samples). Zero
        where :attr:`rho` is (tangent parallel to ``k``) or the point touches the cloud.
        """
        if not np.any(self.rho) or not self.distance > 1e-12:  # rho != 0: |t x k| > 1e-9
            return np.zeros((3, Jp.shape[1]))
        nr = float(np.linalg.norm(np.cross(self.tangent, self.k)))
        dt = np.cross(Jw.T, self.tangent).T
        dk = (Jp - np.outer(self.k, self.k @ Jp)) / self.distance
        dr = np.cross(dt.T, self.k).T + np.cross(self.tangent, dk.T).T
        return (dr - np.outer(self.rho, self.rho @ dr)) / nr


class CloudQuery:
    """Nearest points between backbones and one obstacle cloud (``M x 3``), k-d tree built
    once (``scipy.spatial.cKDTree``)."""

    def __init__(self, cloud) -> None:
        try:
            P = np.array(cloud, dtype=np.float64)
        except (TypeError, ValueError):
            raise SceneError("obstacles must be an M x 3 array of points") from None
        P = P.reshape(1, -1) if P.ndim == 1 else P
        if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 1:
            raise SceneError(f"obstacles must be an M x 3 array, got {P.shape}")
        if not np.all(np.isfinite(P)):
            raise SceneError("obstacle points must be finite")
        self.cloud = P
        self.tree = cKDTree(P)

    def contacts(self, shape, count: int = 1, threshold: float = math.inf) -> list[Contact]:
        """Local minima of the backbone-cloud distance along ``shape``'s densified backbone
        (the fixed base point ``s = 0`` excluded), each refined (:func:`refined`), closest
        first, at most ``count``; the first is the global closest pair. ``threshold`` sets
        :attr:`Contact.active`."""
        backbone = _Backbone(shape)
        s, pos, _ = backbone.densified(DENSIFY)
        keep = s > 0.0
        s = s[keep]
        d, _ = self._nearest(pos[keep])
        found = [backbone.around(s, j, self._nearest) for j in _local_minima(d)[:count]]
        return sorted((self._contact(x, p, t, int(o), dist, threshold)
                       for x, p, t, dist, o in found), key=lambda c: c.distance)

    def _nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distances of ``points`` to the cloud and their nearest cloud points' indices."""
        d, idx = self.tree.query(points)
        return np.atleast_1d(d), np.atleast_1d(idx)

    def _contact(self, s: float, p: np.ndarray, t: np.ndarray, o_index: int, dist: float,
                 threshold: float) -> Contact:
        o = self.cloud[o_index]
        if dist > 1e-12:
            k = (p - o) / dist
        else:  # touching: point away from the cloud's centroid
            away = p - self.cloud.mean(axis=0)
            k = away / max(np.linalg.norm(away), 1e-300)
        rho = np.cross(t, k)
        nr = float(np.linalg.norm(rho))
        rho = rho / nr if nr > 1e-9 else np.zeros(3)
        return Contact(s=float(s), position=p.copy(), obstacle_point=o.copy(), distance=dist,
                       k=k, tangent=t.copy(), rho=rho, active=dist < threshold)


DENSIFY = 4
"""Sub-intervals per integrator interval of the backbone for the distance queries."""

REFINE_SPACING = 2.5e-4
"""Spacing (m) of the backbone points around each minimum found on the densified backbone
(:func:`refined`): where the backbone passes an edge or a corner of an obstacle at distance
``d``, a spacing ``delta`` overestimates ``d`` by up to ``delta^2 / (8 d)`` (2.6e-6 m at
3 mm; the densified backbone alone, 2.25 mm apart at 9 mm steps, gave up to 0.34 mm)."""


class _Backbone:
    """The backbone samples ``(s, p, R e3)`` of a shape (a sample repeated at one arc length,
    an empty segment that would divide by h = 0, dropped) and, per interval, the coefficients
    of the cubic Hermite interpolant of ``p(s)`` with the tangents ``R e3`` (exact at the
    samples, where ``dp/ds = R e3``): ``p = c0 + c1 u + c2 u^2 + c3 u^3``, ``u = s - s_j``."""

    def __init__(self, shape) -> None:
        s = np.asarray(shape.s, dtype=np.float64)
        keep = np.r_[True, np.diff(s) > 0.0]
        self.s = s[keep]
        self.P = np.asarray(shape.positions, dtype=np.float64)[keep]
        self.T = np.asarray(shape.rotations, dtype=np.float64)[keep, :, 2]
        if len(self.s) < 2:
            return
        h = np.diff(self.s)[:, None]
        dp = (self.P[1:] - self.P[:-1]) / h
        t0, t1 = self.T[:-1], self.T[1:]
        self.c = (self.P[:-1], t0, (3 * dp - 2 * t0 - t1) / h, (t0 + t1 - 2 * dp) / h**2)

    def at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions and unit tangents (the interpolant's derivative normalised) at arc
        lengths ``x`` within ``[s[0], s[-1]]``."""
        j = np.clip(np.searchsorted(self.s, x, side="right") - 1, 0, len(self.s) - 2)
        u = (x - self.s[j])[:, None]
        c0, c1, c2, c3 = (c[j] for c in self.c)
        pos = c0 + u * (c1 + u * (c2 + u * c3))
        dpos = c1 + u * (2 * c2 + 3 * u * c3)
        return pos, dpos / np.linalg.norm(dpos, axis=1, keepdims=True)

    def densified(self, factor: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """See :func:`densified`."""
        s, P, T = self.s, self.P, self.T
        if len(s) < 2 or factor <= 1:
            return s, P, T
        x = (s[:-1, None] + np.diff(s)[:, None] * np.arange(factor)[None] / factor).ravel()
        pos, tangent = self.at(x)
        at = np.arange(0, len(x), factor)  # the samples: exact, not interpolated
        pos[at], tangent[at] = P[:-1], T[:-1]
        return np.append(x, s[-1]), np.vstack([pos, P[-1:]]), np.vstack([tangent, T[-1:]])

    def refined(self, lo: float, hi: float,
                spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """See :func:`refined`."""
        if len(self.s) < 2:
            return self.s, self.P, self.T
        lo, hi = max(lo, float(self.s[0])), min(hi, float(self.s[-1]))
        x = np.linspace(lo, hi, max(2, math.ceil((hi - lo) / spacing) + 1))
        return (x, *self.at(x))

    def around(self, s: np.ndarray, j: int, distance):
        """The minimum of ``distance`` (positions -> ``(d, payload)``) refined between the
        neighbours of ``s[j]`` on the densified grid ``s``: ``(s, p, t, d, payload)``."""
        x, P, T = self.refined(s[max(j - 1, 0)], s[min(j + 1, len(s) - 1)], REFINE_SPACING)
        d, payload = distance(P)
        k = int(np.argmin(d))
        return float(x[k]), P[k], T[k], float(d[k]), payload[k]


def densified(shape, factor: int = DENSIFY) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(s, positions, unit tangents)`` of the backbone with ``factor - 1`` points between
    samples: cubic Hermite interpolation of ``p(s)`` with the tangents ``R e3`` (exact at the
    samples, where ``dp/ds = R e3``), its derivative normalised for the tangents."""
    return _Backbone(shape).densified(factor)


def refined(shape, lo: float, hi: float,
            spacing: float = REFINE_SPACING) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(s, positions, unit tangents)`` of the backbone on ``[lo, hi]`` at most ``spacing``
    apart (ends included), by the interpolation of :func:`densified`."""
    return _Backbone(shape).refined(lo, hi, spacing)


def _local_minima(d: np.ndarray) -> list[int]:
    """Indices of the local minima of ``d`` (one per plateau), smallest first; the global
    minimum when there is none."""
    left = np.r_[np.inf, d[:-1]]
    right = np.r_[d[1:], np.inf]
    local = [int(j) for j in np.flatnonzero((d <= left) & (d <= right))
             if j == 0 or d[j - 1] != d[j]] or [int(np.argmin(d))]
    return sorted(local, key=lambda j: d[j])


def clearance(shape, obstacles: Sequence[Obstacle]) -> tuple[float, float, np.ndarray]:
    """Minimum (signed for solids) distance from the backbone to the obstacles (on the
    densified backbone, refined around the minimum).

    Returns ``(distance, arc_length, point)``; ``(nan, nan, nan * 3)`` without obstacles.
    """
    if not obstacles:
        return math.nan, math.nan, np.full(3, np.nan)
    backbone = _Backbone(shape)
    s, P, _ = backbone.densified(DENSIFY)
    best = (math.inf, math.nan, np.full(3, np.nan))
    for obs in obstacles:
        def signed(points, obs=obs):
            return obs.distance(points), points
        x, p, _, d, _ = backbone.around(s, int(np.argmin(obs.distance(P))), signed)
        if d < best[0]:
            best = (d, x, p.copy())
    return best


def barrier_minima(shape, obstacles: Sequence[Obstacle], count: int) -> list[tuple[float, float]]:
    """``(s, d)`` of up to ``count`` local minima of the signed backbone-obstacle distance
    ``d`` (m) along the densified backbone (the base point ``s = 0`` excluded), each refined,
    closest first."""
    if not obstacles:
        return []
    backbone = _Backbone(shape)
    s, P, _ = backbone.densified(DENSIFY)
    keep = s > 0.0
    s, P = s[keep], P[keep]

    def signed(points):
        d = np.min(np.vstack([o.distance(points) for o in obstacles]), axis=0)
        return d, d
    found = sorted((backbone.around(s, j, signed) for j in _local_minima(signed(P)[0])[:count]),
                   key=lambda f: f[3])
    return [(f[0], f[3]) for f in found]


def barrier_points(shape, obstacles: Sequence[Obstacle], count: int) -> list[float]:
    """Arc lengths (m) of :func:`barrier_minima`, closest first."""
    return [s for s, _ in barrier_minima(shape, obstacles, count)]
