"""Obstacles: solids with a signed distance and its gradient, and point clouds.

Every obstacle answers :meth:`Obstacle.nearest`: for points ``p`` the signed distance ``d``
(negative inside a solid) and the unit normal ``n = grad d`` (from the obstacle toward
``p``), so that moving ``p`` by ``dp`` changes the distance by ``n^T dp`` to first order: the
rows of the obstacle barrier (:class:`ctrqp.tasks.ObstacleAvoidance`). Each also carries a
surface point cloud ``points`` (spacing ``spacing``), the paper's obstacle map for the
closest-point search of Section V-C.

* :class:`Cuboid` -- an axis-aligned box;
* :class:`Sphere` -- a ball;
* :class:`Capsule` -- the points within ``radius`` of a segment (a rounded cylinder);
* :class:`PointCloud` -- a scanned surface: the distance to the nearest point less half the
  cloud's ``spacing`` (its sampling gap, so that the barrier cannot slip between samples).

Distances are measured from the backbone centre line (tube radii are not subtracted).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ctrqp.errors import SceneError

__all__ = ["Capsule", "Cuboid", "Obstacle", "PointCloud", "Sphere"]


def _vector(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).copy()
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise SceneError(f"{name} must be a finite 3-vector, got {value!r}")
    return arr


def _positive(value, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise SceneError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise SceneError(f"{name} must be finite and > 0, got {value!r}")
    return x


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Rows of ``v`` normalised; ``fallback`` where a row is zero."""
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    return np.where(norm > 1e-15, v / np.maximum(norm, 1e-300), fallback)


class Obstacle:
    """Base class of obstacles: :meth:`nearest`, and the surface cloud ``points``."""

    points: np.ndarray
    spacing: float

    def nearest(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(d, n)``: signed distance (K,) of each point (K x 3) to the obstacle (m,
        negative inside) and the unit normal (K x 3) pointing from it toward the point."""
        raise NotImplementedError

    def distance(self, positions: np.ndarray) -> np.ndarray:
        """The signed distance of each point (m; negative inside a solid)."""
        return self.nearest(np.atleast_2d(positions))[0]


def _grid(lo: float, hi: float, spacing: float) -> np.ndarray:
    return np.linspace(lo, hi, max(2, math.ceil((hi - lo) / spacing) + 1))


class Cuboid(Obstacle):
    """An axis-aligned solid box (``center``, edge lengths ``size``, m), its surface sampled
    every ``spacing`` m into ``points`` (corners included)."""

    def __init__(self, center, size, spacing: float = 0.002) -> None:
        self.center = _vector(center, "cuboid center")
        self.size = _vector(size, "cuboid size")
        if np.any(self.size <= 0):
            raise SceneError(f"cuboid edge lengths must be > 0, got {self.size}")
        self.spacing = _positive(spacing, "cuboid point spacing")
        axes = [_grid(-0.5 * self.size[i], 0.5 * self.size[i], self.spacing) for i in range(3)]
        faces = []
        for i in range(3):
            j, k = [a for a in range(3) if a != i]
            A, B = np.meshgrid(axes[j], axes[k], indexing="ij")
            for side in (-0.5, 0.5):
                P = np.zeros((A.size, 3))
                P[:, i], P[:, j], P[:, k] = side * self.size[i], A.ravel(), B.ravel()
                faces.append(P)
        self.points = np.unique(np.round(np.vstack(faces), 12), axis=0) + self.center

    def __repr__(self) -> str:
        return (f"Cuboid(center={self.center.tolist()}, size={self.size.tolist()}, "
                f"spacing={self.spacing})")

    def nearest(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rel = np.atleast_2d(positions) - self.center
        half = 0.5 * self.size
        excess = np.abs(rel) - half  # > 0 outside along that axis
        outside = np.maximum(excess, 0.0) * np.sign(rel)
        d_out = np.linalg.norm(outside, axis=1)
        inside = np.max(excess, axis=1)
        d = np.where(d_out > 0.0, d_out, inside)
        face = np.zeros_like(rel)  # inside: the normal of the nearest face
        axis = np.argmax(excess, axis=1)
        face[np.arange(len(rel)), axis] = np.where(rel[np.arange(len(rel)), axis] >= 0, 1.0,
                                                   -1.0)
        n = np.where((d_out > 0.0)[:, None], _unit(outside, face), face)
        return d, n


class Sphere(Obstacle):
    """A solid ball (``center``, ``radius``, m), its surface sampled about every
    ``spacing`` m."""

    def __init__(self, center, radius: float, spacing: float = 0.002) -> None:
        self.center = _vector(center, "sphere center")
        self.radius = _positive(radius, "sphere radius")
        self.spacing = _positive(spacing, "sphere point spacing")
        count = max(8, math.ceil(4.0 * math.pi * self.radius**2 / self.spacing**2))
        k = np.arange(count) + 0.5  # a Fibonacci sphere: near-uniform samples
        polar = np.arccos(1.0 - 2.0 * k / count)
        azimuth = math.pi * (1.0 + math.sqrt(5.0)) * k
        unit = np.column_stack([np.cos(azimuth) * np.sin(polar),
                                np.sin(azimuth) * np.sin(polar), np.cos(polar)])
        self.points = self.center + self.radius * unit

    def __repr__(self) -> str:
        return f"Sphere(center={self.center.tolist()}, radius={self.radius})"

    def nearest(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rel = np.atleast_2d(positions) - self.center
        return (np.linalg.norm(rel, axis=1) - self.radius,
                _unit(rel, np.array([0.0, 0.0, 1.0])))


class Capsule(Obstacle):
    """The points within ``radius`` of the segment ``start`` - ``end`` (m): a cylinder with
    hemispherical caps, its surface sampled about every ``spacing`` m."""

    def __init__(self, start, end, radius: float, spacing: float = 0.002) -> None:
        self.start = _vector(start, "capsule start")
        self.end = _vector(end, "capsule end")
        self.radius = _positive(radius, "capsule radius")
        self.spacing = _positive(spacing, "capsule point spacing")
        axis = self.end - self.start
        length = float(np.linalg.norm(axis))
        if not length > 0:
            raise SceneError("a capsule needs distinct start and end points")
        self.axis = axis / length
        caps = Sphere(self.start, self.radius, self.spacing).points
        caps = np.vstack([caps, caps + axis])
        helper = np.eye(3)[int(np.argmin(np.abs(self.axis)))]
        u = np.cross(self.axis, helper)
        u /= np.linalg.norm(u)
        v = np.cross(self.axis, u)
        phi = np.linspace(0, 2 * math.pi, max(8, math.ceil(2 * math.pi * self.radius
                                                            / self.spacing)), endpoint=False)
        t = _grid(0.0, length, self.spacing)
        ring = self.radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
        side = (self.start + t[:, None, None] * self.axis + ring[None]).reshape(-1, 3)
        self.points = np.vstack([side, caps])
        self.length = length

    def __repr__(self) -> str:
        return (f"Capsule(start={self.start.tolist()}, end={self.end.tolist()}, "
                f"radius={self.radius})")

    def nearest(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rel = np.atleast_2d(positions) - self.start
        t = np.clip(rel @ self.axis, 0.0, self.length)
        off = rel - t[:, None] * self.axis
        helper = np.cross(self.axis, np.eye(3)[int(np.argmin(np.abs(self.axis)))])
        return (np.linalg.norm(off, axis=1) - self.radius,
                _unit(off, helper / np.linalg.norm(helper)))


class PointCloud(Obstacle):
    """A scanned obstacle surface: points (M x 3, m) sampled about ``spacing`` m apart; its
    distance is to the nearest point less ``spacing / 2`` (the sampling gap as a margin)."""

    def __init__(self, points, spacing: float = 0.0) -> None:
        P = np.asarray(points, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) < 1 or not np.all(np.isfinite(P)):
            raise SceneError(f"a point cloud must be a finite M x 3 array, got {P.shape}")
        if not (math.isfinite(spacing) and spacing >= 0):
            raise SceneError(f"point cloud spacing must be >= 0, got {spacing!r}")
        self.points = P
        self.spacing = float(spacing)
        self.tree = cKDTree(P)

    def __repr__(self) -> str:
        return f"PointCloud({len(self.points)} points, spacing={self.spacing})"

    def nearest(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        X = np.atleast_2d(positions)
        d, idx = self.tree.query(X)
        away = X - self.points.mean(axis=0)
        n = _unit(X - self.points[np.atleast_1d(idx)], _unit(away, np.array([0.0, 0.0, 1.0])))
        return np.atleast_1d(d) - 0.5 * self.spacing, n
