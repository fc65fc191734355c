"""Obstacle avoidance: the paper's rows at the closest point (Section V-C) and a barrier."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ctrqp.errors import SceneError, TaskDefinitionError
from ctrqp.scene.queries import CloudQuery, Contact, barrier_minima, clearance, merged_cloud
from ctrqp.scene.solids import Obstacle, PointCloud
from ctrqp.tasks.base import Equality, Inequality, Task, check_dt, check_gain, check_positive

__all__ = ["ACCEPT_TOLERANCE", "Contact", "ObstacleAvoidance"]

_MODES = ("equality", "barrier", "inequality", "both")

ACCEPT_TOLERANCE = 1e-5
"""How far (m) a step actually taken may end inside an obstacle before the barrier refuses
it (:meth:`ObstacleAvoidance.admits`)."""


def _solids(obstacles) -> tuple[Obstacle, ...]:
    """Obstacles as solids: an :class:`Obstacle`, a sequence of them, or a bare cloud
    (``M x 3``, taken as a :class:`ctrqp.scene.PointCloud`)."""
    if isinstance(obstacles, Obstacle):
        return (obstacles,)
    if isinstance(obstacles, Sequence) and obstacles and all(isinstance(o, Obstacle)
                                                             for o in obstacles):
        return tuple(obstacles)
    try:
        return (PointCloud(np.array(obstacles, dtype=np.float64).reshape(-1, 3)),)
    except (TypeError, ValueError, SceneError):
        raise TaskDefinitionError("obstacles must be ctrqp.scene obstacles or an M x 3 array "
                                  "of points") from None


class ObstacleAvoidance(Task):
    """Avoid obstacles: :mod:`ctrqp.scene` solids (:class:`~ctrqp.scene.Cuboid`,
    :class:`~ctrqp.scene.Sphere`, :class:`~ctrqp.scene.Capsule`) or point clouds (an
    ``M x 3`` array is a :class:`~ctrqp.scene.PointCloud`).

    ``mode="equality"`` (the paper, Section V-C)
        each step the backbone samples (the base point ``s = 0`` excluded) are matched to
        their nearest points of the obstacles' surface clouds (:class:`ctrqp.scene.CloudQuery`);
        the closest pair gives ``k`` (unit, obstacle to robot), the tangent ``t = R e3`` and
        ``rho = t x k``. Below ``threshold``: rows ``rho^T J_v q-dot = speed`` and
        ``k^T J_v q-dot = 0`` at that point (``J_v`` its position Jacobian): slide sideways at
        ``speed`` (m/s; its sign picks the side) without approaching. The ``rho`` row is
        dropped where ``t`` is parallel to ``k`` (possible only at the tip).
    ``mode="barrier"`` (for the QP and the limit-safe closed forms; 0.1 name ``"inequality"``)
        at up to ``count`` local minima of the *signed* distance ``d`` along the backbone
        (densified between its samples and refined, :func:`ctrqp.scene.barrier_minima`) that
        are closer than ``threshold``, the row ``-n^T J_v q-dot <= approach_gain (d -
        safety_distance) / dt`` with ``n`` the obstacle's outward normal there: no point
        approaches by more than ``approach_gain`` of its remaining distance per step (to first
        order), and a point inside is pushed out. In the control loop the step actually
        taken is checked (:meth:`admits`): a step that ends inside an obstacle is halved and
        re-planned (:func:`ctrqp.control.control_step`); give ``safety_distance`` a little
        room (e.g. 0.5 mm) for the curvature of the obstacle and of the map.
    ``mode="both"``
        the paper's rows at the closest point and the barrier.

    :meth:`closest` exposes the paper's contact (for the body-VMI objective and logging).
    """

    type_name = "obstacle_avoidance"
    file_inputs = ("obstacles",)

    def __init__(self, obstacles: Obstacle | Sequence[Obstacle] | ArrayLike, *,
                 threshold: float, speed: float,
                 mode: Literal["equality", "barrier", "inequality", "both"] = "equality",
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
        self.mode = "barrier" if mode == "inequality" else mode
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
        """Replace the obstacles (solids, or an ``M x 3`` cloud)."""
        self.solids = _solids(obstacles)
        cloud = merged_cloud(self.solids)
        assert cloud is not None  # _solids gives at least one obstacle
        try:
            self._query = CloudQuery(cloud)
        except SceneError as exc:
            raise TaskDefinitionError(str(exc)) from None
        self.obstacles = self._query.cloud
        self._cache = None
        self._barrier: tuple[object, list[float]] | None = None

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

    def _used(self, shape) -> Contact | None:
        contact = self.contacts(shape)[0]
        return contact if self.mode in ("equality", "both") and contact.active else None

    def barrier(self, shape) -> list[float]:
        """Arc lengths of the barrier's points at ``shape``: local minima of the signed
        distance closer than ``threshold`` (at most ``count``; none in ``"equality"``
        mode)."""
        if self.mode not in ("barrier", "both"):
            return []
        if self._barrier is not None and self._barrier[0] is shape:
            return self._barrier[1]
        near = [s for s, d in barrier_minima(shape, self.solids, self.count)
                if d < self.threshold]
        self._barrier = (shape, near)
        return near

    def _nearest(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        """The signed distance of ``p`` to the closest obstacle and that obstacle's normal."""
        best = (np.inf, np.zeros(3))
        for o in self.solids:
            d, n = o.nearest(p[None, :])
            if d[0] < best[0]:
                best = (float(d[0]), n[0])
        return best

    # ------------------------------------------------------------------ protocol
    def points(self, shape) -> list[float]:
        eq = self._used(shape)
        return sorted({*self.barrier(shape), *([] if eq is None else [eq.s])})

    def equality(self, kin, dt) -> Equality | None:
        eq = self._used(kin.shape)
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
        pts = self.barrier(kin.shape)
        if not pts:
            return None
        dt = check_dt(dt)
        G, h = [], []
        for s in pts:
            point = self.body_point(kin, s)
            d, n = self._nearest(point.position)
            G.append(-(n @ point.Jp))
            h.append(self.approach_gain * (d - self.safety_distance) / dt)
        return Inequality(G=np.vstack(G), h=np.array(h),
                          names=self.row_names(*[f"barrier{j}" for j in range(len(pts))]))

    def admits(self, shape) -> bool:
        """Whether ``shape`` is outside every obstacle (within :data:`ACCEPT_TOLERANCE`);
        always true outside the barrier modes. The rows plan ``safety_distance`` of clearance,
        so that a step whose first-order plan was off by less than that is still admitted."""
        if self.mode not in ("barrier", "both"):
            return True
        return clearance(shape, self.solids)[0] >= -ACCEPT_TOLERANCE
