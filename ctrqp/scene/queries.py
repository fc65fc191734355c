"""Distance queries between backbones and obstacles.

* :class:`CloudQuery` -- the paper's point of interest (Section V-C): the backbone samples
  matched to their nearest points of an obstacle cloud with a k-d tree; local minima of that
  distance along the backbone are the :class:`Contact` s. The paper's obstacle rows and the
  recorded oriented VMI use this one implementation.
* :func:`clearance` -- the signed backbone-obstacle distance, and :func:`barrier_points` --
  its local minima along the backbone, on the backbone samples with three linear in-betweens
  per interval: where the obstacle barrier puts its rows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ctrqp.errors import SceneError
from ctrqp.scene.solids import Obstacle

__all__ = ["CloudQuery", "Contact", "barrier_points", "clearance", "merged_cloud"]


def merged_cloud(obstacles: Sequence[Obstacle]) -> np.ndarray | None:
    """Every obstacle's surface points stacked (M x 3), or ``None`` without obstacles."""
    if not obstacles:
        return None
    return np.vstack([o.points for o in obstacles])


@dataclass(frozen=True)
class Contact:
    """A closest point pair between the backbone and an obstacle cloud.

    ``s`` and ``index`` locate the backbone sample (``shape.s[index] == s``), ``position`` is
    that point, ``obstacle_point`` its nearest obstacle point, ``distance`` their distance
    (m). ``k`` is the unit vector from the obstacle point to the robot point, ``tangent`` the
    backbone tangent ``R e3`` there and ``rho = (R e3) x k`` normalised (the zero vector when
    the tangent is parallel to ``k``). ``active`` means ``distance < threshold``.
    """

    s: float
    index: int
    position: np.ndarray
    obstacle_point: np.ndarray
    distance: float
    k: np.ndarray
    tangent: np.ndarray
    rho: np.ndarray
    active: bool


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
        """Local minima of the backbone-cloud distance along ``shape``'s backbone samples
        (the fixed base point ``s = 0`` excluded), closest first, at most ``count``; the first
        is the global closest pair. ``threshold`` sets :attr:`Contact.active`."""
        pos = np.asarray(shape.positions)
        s = np.asarray(shape.s)
        cand = np.flatnonzero(s > 0.0)
        d, idx = self.tree.query(pos[cand])
        d = np.atleast_1d(d)
        idx = np.atleast_1d(idx)
        left = np.r_[np.inf, d[:-1]]
        right = np.r_[d[1:], np.inf]
        local = np.flatnonzero((d <= left) & (d <= right))
        # plateaus: keep one sample per run of equal distances
        minima = [int(j) for j in local if j == 0 or d[j - 1] != d[j]] or [int(np.argmin(d))]
        order = sorted(minima, key=lambda j: d[j])[:count]
        return [self._contact(shape, int(cand[j]), int(idx[j]), float(d[j]), threshold)
                for j in order]

    def _contact(self, shape, i: int, o_index: int, dist: float, threshold: float) -> Contact:
        pos = np.asarray(shape.positions)
        o = self.cloud[o_index]
        if dist > 1e-12:
            k = (pos[i] - o) / dist
        else:  # touching: point away from the cloud's centroid
            away = pos[i] - self.cloud.mean(axis=0)
            k = away / max(np.linalg.norm(away), 1e-300)
        t = np.asarray(shape.rotations[i])[:, 2].copy()
        rho = np.cross(t, k)
        nr = float(np.linalg.norm(rho))
        rho = rho / nr if nr > 1e-9 else np.zeros(3)
        return Contact(s=float(shape.s[i]), index=i, position=pos[i].copy(),
                       obstacle_point=o.copy(), distance=dist, k=k, tangent=t, rho=rho,
                       active=dist < threshold)


DENSIFY = 4
"""Sub-intervals per backbone interval for the distance queries (three in-betweens)."""


def _densify(s: np.ndarray, P: np.ndarray, factor: int = DENSIFY
             ) -> tuple[np.ndarray, np.ndarray]:
    """Backbone samples with ``factor - 1`` linear in-betweens per interval."""
    if len(s) < 2 or factor <= 1:
        return s, P
    t = np.linspace(0.0, 1.0, factor, endpoint=False)
    ss = (s[:-1, None] + t[None] * np.diff(s)[:, None]).ravel()
    PP = (P[:-1, None] + t[None, :, None] * np.diff(P, axis=0)[:, None]).reshape(-1, 3)
    return np.append(ss, s[-1]), np.vstack([PP, P[-1:]])


def clearance(shape, obstacles: Sequence[Obstacle]) -> tuple[float, float, np.ndarray]:
    """Minimum (signed for solids) distance from the backbone to the obstacles.

    Measured on the backbone samples with three linear in-betweens per interval. Returns
    ``(distance, arc_length, point)``; ``(nan, nan, nan * 3)`` without obstacles.
    """
    if not obstacles:
        return math.nan, math.nan, np.full(3, np.nan)
    s, P = _densify(np.asarray(shape.s), np.asarray(shape.positions))
    best = (math.inf, math.nan, np.full(3, np.nan))
    for obs in obstacles:
        d = obs.distance(P)
        j = int(np.argmin(d))
        if d[j] < best[0]:
            best = (float(d[j]), float(s[j]), P[j].copy())
    return best


def barrier_points(shape, obstacles: Sequence[Obstacle], count: int) -> list[float]:
    """Arc lengths (m) of up to ``count`` local minima of the signed backbone-obstacle
    distance along the densified backbone (the base point ``s = 0`` excluded), closest
    first."""
    if not obstacles:
        return []
    s, P = _densify(np.asarray(shape.s), np.asarray(shape.positions))
    keep = s > 0.0
    s, P = s[keep], P[keep]
    d = np.min(np.vstack([o.distance(P) for o in obstacles]), axis=0)
    left = np.r_[np.inf, d[:-1]]
    right = np.r_[d[1:], np.inf]
    local = [int(j) for j in np.flatnonzero((d <= left) & (d <= right))
             if j == 0 or d[j - 1] != d[j]]
    return [float(s[j]) for j in sorted(local, key=lambda j: d[j])[:count]]
