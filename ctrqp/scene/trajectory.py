"""Desired tip trajectories: one target point per control step."""

from __future__ import annotations

import itertools

import numpy as np

from ctrqp.errors import SceneError

__all__ = ["Trajectory"]


class Trajectory:
    """Desired tip positions ``points`` (N x 3, m, read-only), one per control step.

    ``corners`` are the indices of points that are vertices of a polyline (the 90-degree
    turns of a square); ``name`` is descriptive.
    """

    def __init__(self, points, corners=(), name: str = "trajectory") -> None:
        pts = np.array(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 1:
            raise SceneError(f"trajectory points must be N x 3 with N >= 1, got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise SceneError("trajectory points must be finite")
        pts.setflags(write=False)
        self.points = pts
        self.corners = tuple(int(c) for c in corners)
        self.name = name

    def __len__(self) -> int:
        return len(self.points)

    def __repr__(self) -> str:
        return f"Trajectory({self.name!r}, {len(self)} points, corners={self.corners})"

    @classmethod
    def line(cls, start, end, points: int, *, include_start: bool = False) -> Trajectory:
        """``points`` equally spaced targets from ``start`` (excluded unless asked) to ``end``."""
        start, end = np.asarray(start, float), np.asarray(end, float)
        t = np.linspace(0.0, 1.0, points + (0 if include_start else 1))
        if not include_start:
            t = t[1:]
        return cls(start + t[:, None] * (end - start), (), "line")

    @classmethod
    def polyline(cls, vertices, points_per_segment: int, *, closed: bool = False) -> Trajectory:
        """Targets along the polyline ``vertices[0] -> vertices[1] -> ...`` (back to the first
        when ``closed``), ``points_per_segment`` per edge; the first vertex is the start and not
        itself a target. ``corners`` are the steps whose target is a vertex."""
        v = np.asarray(vertices, dtype=np.float64)
        if closed:
            v = np.vstack([v, v[:1]])
        pts, corners = [], []
        for a, b in itertools.pairwise(v):
            for j in range(1, points_per_segment + 1):
                pts.append(a + (b - a) * j / points_per_segment)
            corners.append(len(pts) - 1)
        return cls(np.array(pts), tuple(corners), "polyline")

    @classmethod
    def circle(cls, start, center, axis, points: int) -> Trajectory:
        """The circle that ``start`` describes turning about the axis through ``center`` along
        ``axis`` (counter-clockwise seen from the tip of ``axis``, the right-hand rule):
        ``points`` targets equally spaced in angle, the last one ``start`` again (``start``
        itself is not a target; :meth:`repeated` goes round several times). The radius is the
        distance from ``start`` to the axis (> 0)."""
        try:
            p0, c, a = (np.asarray(v, dtype=np.float64).reshape(3) for v in (start, center, axis))
        except (TypeError, ValueError):
            raise SceneError(f"the circle's start, center and axis must be 3-vectors, got "
                             f"{start!r}, {center!r}, {axis!r}") from None
        if not (np.isfinite(p0).all() and np.isfinite(c).all()):
            raise SceneError(f"the circle's start and center must be finite, got {p0}, {c}")
        norm = float(np.linalg.norm(a))
        if not (np.isfinite(norm) and norm > 0.0):
            raise SceneError(f"the circle's axis must be a finite non-zero vector, got {axis!r}")
        e3 = a / norm
        r = (p0 - c) - ((p0 - c) @ e3) * e3  # from the circle's centre to start
        radius = float(np.linalg.norm(r))
        if not radius > 1e-9 * max(1.0, float(np.linalg.norm(p0 - c))):
            raise SceneError(f"start {p0.tolist()} lies on the circle's axis: radius 0")
        if not isinstance(points, int | np.integer) or points < 3:
            raise SceneError(f"the circle needs points >= 3, got {points!r}")
        angle = 2.0 * np.pi * np.arange(1, points + 1) / points
        e2 = np.cross(e3, r)  # r turned by 90 degrees about the axis, |e2| = radius
        pts = (p0 - r) + np.cos(angle)[:, None] * r + np.sin(angle)[:, None] * e2
        return cls(pts, (), "circle")

    def repeated(self, times: int) -> Trajectory:
        """The trajectory run ``times`` times in a row (a closed path repeated)."""
        if not isinstance(times, int) or times < 1:
            raise SceneError(f"times must be a positive integer, got {times!r}")
        n = len(self)
        corners = [c + k * n for k in range(times) for c in self.corners]
        return Trajectory(np.tile(self.points, (times, 1)), corners, self.name)
