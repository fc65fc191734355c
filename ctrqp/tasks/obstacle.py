"""Obstacle avoidance at the body point closest to an obstacle point cloud (Section V-C)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ctrqp.errors import TaskDefinitionError
from ctrqp.tasks.base import Equality, Inequality, Task, check_dt, check_gain, check_positive

__all__ = ["Contact", "ObstacleAvoidance"]

_MODES = ("equality", "inequality", "both")


@dataclass(frozen=True)
class Contact:
    """A closest point pair between the backbone and the obstacle cloud.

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


class ObstacleAvoidance(Task):
    """Avoid an obstacle given as a point cloud (``M x 3``, e.g. samples of its surface).

    Each step, the backbone samples ``shape.positions`` (the fixed base point ``s = 0``
    excluded) are matched to their nearest obstacle points with a k-d tree
    (``scipy.spatial.cKDTree``, built once); the closest pair gives ``k`` (unit, obstacle to
    robot), the tangent ``t = R e3`` and ``rho = t x k`` (normalised). Below ``threshold``:

    ``mode="equality"`` (the paper, Section V-C)
        rows ``rho^T J_v q-dot = speed`` and ``k^T J_v q-dot = 0`` at that point, with
        ``J_v`` its position Jacobian: slide sideways at ``speed`` (m/s; its sign picks the
        side) without approaching. The ``rho`` row is dropped where ``t`` is parallel to
        ``k`` (possible only at the tip).
    ``mode="inequality"`` (for the QP)
        ``-k^T J_v q-dot <= approach_gain (d - safety_distance) / dt`` at up to ``count``
        local minima of the distance along the backbone (closest first): the approach speed
        is bounded by the remaining distance, so (to first order) no point gets closer than
        ``safety_distance`` after the step.
    ``mode="both"``
        the equality rows at the closest point and the inequalities.

    :meth:`closest` exposes the contact (for the body-VMI objective and for logging).
    """

    def __init__(self, obstacles, *, threshold: float, speed: float, mode: str = "equality",
                 safety_distance: float = 0.0, approach_gain: float = 1.0, count: int = 1,
                 name: str = "obstacle") -> None:
        super().__init__(name=name)
        self.set_obstacles(obstacles)
        self.threshold = check_positive(threshold, "obstacle threshold")
        try:
            self.speed = float(speed)
        except (TypeError, ValueError):
            raise TaskDefinitionError(f"speed must be a number (m/s), got {speed!r}") from None
        if not np.isfinite(self.speed):
            raise TaskDefinitionError(f"speed must be finite, got {speed!r}")
        if mode not in _MODES:
            raise TaskDefinitionError(f"mode must be one of {_MODES}, got {mode!r}")
        self.mode = mode
        self.safety_distance = check_positive(safety_distance, "safety_distance",
                                              allow_zero=True)
        if self.safety_distance >= self.threshold:
            raise TaskDefinitionError(
                f"safety_distance {self.safety_distance} m must be below the threshold "
                f"{self.threshold} m")
        self.approach_gain = check_gain(approach_gain, "approach_gain")
        if not isinstance(count, (int, np.integer)) or isinstance(count, bool) or count < 1:
            raise TaskDefinitionError(f"count must be a positive integer, got {count!r}")
        self.count = int(count)
        self._cache: tuple[object, list[Contact]] | None = None

    def set_obstacles(self, obstacles) -> None:
        """Replace the obstacle point cloud (``M x 3``, m)."""
        try:
            cloud = np.array(obstacles, dtype=np.float64)
        except (TypeError, ValueError):
            raise TaskDefinitionError("obstacles must be an M x 3 array of points") from None
        cloud = cloud.reshape(1, -1) if cloud.ndim == 1 else cloud
        if cloud.ndim != 2 or cloud.shape[1] != 3 or cloud.shape[0] < 1:
            raise TaskDefinitionError(f"obstacles must be an M x 3 array, got {cloud.shape}")
        if not np.all(np.isfinite(cloud)):
            raise TaskDefinitionError("obstacle points must be finite")
        self.obstacles = cloud
        self._tree = cKDTree(cloud)
        self._cache = None

    # ------------------------------------------------------------------ geometry
    def contacts(self, shape) -> list[Contact]:
        """Local minima of the backbone-obstacle distance along the backbone, closest first
        (at most ``max(count, 1)``; the first is the global closest pair)."""
        if self._cache is not None and self._cache[0] is shape:
            return self._cache[1]
        pos = np.asarray(shape.positions)
        s = np.asarray(shape.s)
        cand = np.flatnonzero(s > 0.0)  # the base point s = 0 cannot move
        d, idx = self._tree.query(pos[cand])
        d = np.atleast_1d(d)
        idx = np.atleast_1d(idx)
        left = np.r_[np.inf, d[:-1]]
        right = np.r_[d[1:], np.inf]
        minima = np.flatnonzero((d <= left) & (d <= right))
        # plateaus: keep one sample per run of equal distances
        minima = [j for j in minima if j == 0 or d[j - 1] != d[j]] or [int(np.argmin(d))]
        order = sorted(minima, key=lambda j: d[j])[:self.count]
        out = []
        for j in order:
            i = int(cand[j])
            o = self.obstacles[int(idx[j])]
            diff = pos[i] - o
            dist = float(d[j])
            if dist > 1e-12:
                k = diff / dist
            else:  # touching: point away from the cloud's centroid
                away = pos[i] - self.obstacles.mean(axis=0)
                k = away / max(np.linalg.norm(away), 1e-300)
            t = shape.rotations[i][:, 2].copy()
            rho = np.cross(t, k)
            nr = float(np.linalg.norm(rho))
            rho = rho / nr if nr > 1e-9 else np.zeros(3)
            out.append(Contact(s=float(s[i]), index=i, position=pos[i].copy(),
                               obstacle_point=o.copy(), distance=dist, k=k, tangent=t,
                               rho=rho, active=dist < self.threshold))
        self._cache = (shape, out)
        return out

    def closest(self, shape) -> Contact:
        """The closest backbone-obstacle pair (active or not)."""
        return self.contacts(shape)[0]

    def _used(self, shape) -> tuple[Contact | None, list[Contact]]:
        cs = self.contacts(shape)
        eq = cs[0] if self.mode in ("equality", "both") and cs[0].active else None
        ineq = ([c for c in cs if c.active] if self.mode in ("inequality", "both") else [])
        return eq, ineq

    # ------------------------------------------------------------------ protocol
    def points(self, shape) -> list[float]:
        eq, ineq = self._used(shape)
        pts = [c.s for c in ineq]
        if eq is not None:
            pts.append(eq.s)
        return sorted(set(pts))

    def equality(self, kin, dt) -> Equality | None:
        eq, _ = self._used(kin.shape)
        if eq is None:
            return None
        Jv = self.body_point(kin, eq.s).Jp
        if np.linalg.norm(eq.rho) > 0.0:
            return Equality(np.vstack([eq.rho @ Jv, eq.k @ Jv]), np.array([self.speed, 0.0]),
                            self.row_names("rho", "k"))
        return Equality((eq.k @ Jv)[None, :], np.zeros(1), self.row_names("k"))

    def inequality(self, kin, dt) -> Inequality | None:
        _, ineq = self._used(kin.shape)
        if not ineq:
            return None
        dt = check_dt(dt)
        G = np.vstack([-(c.k @ self.body_point(kin, c.s).Jp) for c in ineq])
        h = np.array([self.approach_gain * (c.distance - self.safety_distance) / dt
                      for c in ineq])
        return Inequality(G=G, h=h, names=self.row_names(*[f"approach{j}"
                                                            for j in range(len(ineq))]))
