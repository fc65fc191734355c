"""Obstacle avoidance at the body point closest to an obstacle point cloud (Section V-C)."""

from __future__ import annotations

import numpy as np

from ctrqp.errors import SceneError, TaskDefinitionError
from ctrqp.scene.obstacles import CloudQuery, Contact
from ctrqp.tasks.base import Equality, Inequality, Task, check_dt, check_gain, check_positive

__all__ = ["Contact", "ObstacleAvoidance"]

_MODES = ("equality", "inequality", "both")


class ObstacleAvoidance(Task):
    """Avoid an obstacle given as a point cloud (``M x 3``, e.g. samples of its surface).

    Each step, the backbone samples ``shape.positions`` (the fixed base point ``s = 0``
    excluded) are matched to their nearest obstacle points
    (:class:`ctrqp.scene.CloudQuery`); the closest pair gives ``k`` (unit, obstacle to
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

    type_name = "obstacle_avoidance"
    file_inputs = ("obstacles",)

    def __init__(self, obstacles, *, threshold: float, speed: float, mode: str = "equality",
                 safety_distance: float = 0.0, approach_gain: float = 1.0, count: int = 1,
                 soft: bool = False, cost: float = 1.0, priority: int = 0,
                 name: str = "obstacle") -> None:
        super().__init__(name=name, soft=soft, cost=cost, priority=priority)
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
            self._query = CloudQuery(obstacles)
        except SceneError as exc:
            raise TaskDefinitionError(str(exc)) from None
        self.obstacles = self._query.cloud
        self._cache = None

    # ------------------------------------------------------------------ geometry
    def contacts(self, shape) -> list[Contact]:
        """Local minima of the backbone-obstacle distance along the backbone, closest first
        (at most ``count``; the first is the global closest pair; see
        :meth:`ctrqp.scene.CloudQuery.contacts`)."""
        if self._cache is not None and self._cache[0] is shape:
            return self._cache[1]
        out = self._query.contacts(shape, self.count, self.threshold)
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
        point = self.body_point(kin, eq.s)
        dirs = np.vstack([eq.rho, eq.k]) if np.linalg.norm(eq.rho) > 0.0 else eq.k[None, :]
        dA = None if point.dJp is None else np.einsum("ri,ijk->rjk", dirs, point.dJp)
        if len(dirs) == 2:
            return Equality(dirs @ point.Jp, np.array([self.speed, 0.0]),
                            self.row_names("rho", "k"), dA=dA)
        return Equality(dirs @ point.Jp, np.zeros(1), self.row_names("k"), dA=dA)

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
