"""Obstacles and the distance queries between them and a backbone.

Obstacles are :class:`Cuboid` (a solid box with a signed distance, sampled on its surface as
the point cloud of the paper's obstacle map, Section V-C) or :class:`PointCloud` (a bare
cloud, e.g. a scanned surface, whose distance is the nearest-point distance). Distances are
measured from the backbone centre line (tube radii are not subtracted).

Two queries:

* :class:`CloudQuery` -- the paper's point of interest: the backbone samples matched to their
  nearest cloud points with a k-d tree; local minima of that distance along the backbone are
  the :class:`Contact` s. :class:`ctrqp.tasks.ObstacleAvoidance` and the recorded indices
  use this one implementation.
* :func:`clearance` -- the (signed) backbone-obstacle distance, on the backbone samples with
  three linear in-betweens per interval.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ctrqp.errors import SceneError

__all__ = ["CloudQuery", "Contact", "Cuboid", "Obstacle", "PointCloud", "clearance",
           "merged_cloud"]


class Obstacle:
    """Base class of obstacles: a surface point cloud ``points`` (M x 3, m) and a distance."""

    points: np.ndarray

    def distance(self, positions: np.ndarray) -> np.ndarray:
        """Distance of each point (K x 3) to the obstacle (m); negative inside a solid."""
        raise NotImplementedError


def _finite_vector(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).copy()
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise SceneError(f"{name} must be a finite 3-vector, got {value!r}")
    return arr


def _cuboid_surface(center: np.ndarray, size: np.ndarray, spacing: float) -> np.ndarray:
    """Points on the six faces of a box, at most ``spacing`` apart (corners included)."""
    axes = [np.linspace(-0.5 * size[i], 0.5 * size[i],
                        max(2, math.ceil(size[i] / spacing) + 1)) for i in range(3)]
    faces = []
    for i in range(3):
        j, k = [a for a in range(3) if a != i]
        A, B = np.meshgrid(axes[j], axes[k], indexing="ij")
        for side in (-0.5, 0.5):
            P = np.zeros((A.size, 3))
            P[:, i] = side * size[i]
            P[:, j] = A.ravel()
            P[:, k] = B.ravel()
            faces.append(P)
    P = np.unique(np.round(np.vstack(faces), 12), axis=0)
    return P + center


class Cuboid(Obstacle):
    """An axis-aligned solid box (``center``, edge lengths ``size``, m) whose surface is
    sampled every ``spacing`` m into the point cloud ``points``."""

    def __init__(self, center, size, spacing: float = 0.002) -> None:
        self.center = _finite_vector(center, "cuboid center")
        self.size = _finite_vector(size, "cuboid size")
        if np.any(self.size <= 0):
            raise SceneError(f"cuboid edge lengths must be > 0, got {self.size}")
        if not (math.isfinite(spacing) and spacing > 0):
            raise SceneError(f"cuboid point spacing must be > 0, got {spacing}")
        self.spacing = float(spacing)
        self.points = _cuboid_surface(self.center, self.size, self.spacing)

    def __repr__(self) -> str:
        return (f"Cuboid(center={self.center.tolist()}, size={self.size.tolist()}, "
                f"spacing={self.spacing})")

    def distance(self, positions: np.ndarray) -> np.ndarray:
        """Signed distance of each point to the box (m): negative inside."""
        d = np.abs(np.atleast_2d(positions) - self.center) - 0.5 * self.size
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
        inside = np.minimum(np.max(d, axis=1), 0.0)
        return outside + inside


class PointCloud(Obstacle):
    """A bare obstacle point cloud (M x 3, m); its distance is to the nearest point."""

    def __init__(self, points) -> None:
        P = np.asarray(points, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) < 1 or not np.all(np.isfinite(P)):
            raise SceneError(f"a point cloud must be a finite M x 3 array, got {P.shape}")
        self.points = P

    def __repr__(self) -> str:
        return f"PointCloud({len(self.points)} points)"

    def distance(self, positions: np.ndarray) -> np.ndarray:
        return cKDTree(self.points).query(np.atleast_2d(positions))[0]


def merged_cloud(obstacles: Sequence[Obstacle]) -> np.ndarray | None:
    """Every obstacle's points stacked (M x 3), or ``None`` without obstacles."""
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


def _densify(s: np.ndarray, P: np.ndarray, factor: int = 4) -> tuple[np.ndarray, np.ndarray]:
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
