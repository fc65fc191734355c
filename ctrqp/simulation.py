"""Closed-loop simulation: trajectory -> task stack -> controller -> joint update -> record.

The paper's simulation study (Section V): for each point of a desired tip trajectory the
controller is given **one iteration** of length ``dt`` (0.5 s in the paper) to move the robot
toward it. One step ``k`` of :func:`simulate`:

1. build the task stack for the target ``p_d[k]`` at the current shape and prepare the
   kinematics it needs (:func:`ctrqp.tasks.prepare`: Jacobians, Hessians, body points);
2. ask the controller for ``q-dot`` (:meth:`solve` of a solver of :mod:`ctrqp.solvers`);
3. integrate ``q <- q + q-dot dt`` (explicit Euler, the paper's single iteration);
4. re-solve the shape at the new ``q`` under the scenario's tip wrench, warm-started from the
   previous shape (so the run follows one equilibrium branch);
5. record, *at the new state*: ``q``, ``q-dot``, tip, target, position error
   ``|p(q_k+1) - p_d[k]|``, the indices (tip VMI, joint-limit weighted tip VMI, oriented VMI
   at the point of interest -- the backbone point closest to an obstacle, along
   ``rho = (R e3) x k`` -- and the oriented compliance along the load direction), the signed
   backbone-obstacle distance, the active constraints and the solver time.

A failed shape solve, an update that leaves the valid joint space, or a controller that
cannot answer ends the run with :class:`~ctrqp.errors.SimulationError` naming the step and the
reason; its ``result`` keeps everything recorded before (``completed`` is ``False``).

Obstacles are :class:`Cuboid` (solid boxes, sampled on their surface as the point cloud the
obstacle-avoidance task searches) or :class:`PointCloud`; the recorded distance is signed for
a cuboid (negative inside it) and the nearest-point distance for a bare point cloud. Both are
measured from the backbone centre line (tube radii are not subtracted).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ctrqp.errors import CtrqpError, SimulationError

__all__ = [
    "INDEX_NAMES",
    "Cuboid",
    "PointCloud",
    "SimulationResult",
    "Trajectory",
    "closest_obstacle_point",
    "make_solver",
    "obstacle_distance",
    "simulate",
    "to_jsonable",
]

INDEX_NAMES = ("vmi", "vmi_weighted", "oriented_vmi", "oriented_cmi")
"""Indices recorded at every step (see :class:`SimulationResult`)."""


# =============================================================================== geometry
@dataclass(frozen=True)
class Trajectory:
    """Desired tip positions ``points`` (N x 3, m), one per control step.

    ``corners`` are the indices of points that are vertices of a polyline (the 90-degree
    turns of a square); ``name`` is descriptive.
    """

    points: np.ndarray
    corners: tuple[int, ...] = ()
    name: str = "trajectory"

    def __post_init__(self) -> None:
        pts = np.array(self.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 1:
            raise ValueError(f"trajectory points must be N x 3 with N >= 1, got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("trajectory points must be finite")
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "corners", tuple(int(c) for c in self.corners))

    def __len__(self) -> int:
        return len(self.points)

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


class Obstacle:
    """Base class of obstacles: a surface point cloud and a (signed) distance."""

    points: np.ndarray

    def distance(self, positions: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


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


@dataclass(frozen=True)
class Cuboid(Obstacle):
    """An axis-aligned solid box (``center``, edge lengths ``size``, m) whose surface is
    sampled every ``spacing`` m into the point cloud ``points`` (the paper's obstacle map)."""

    center: np.ndarray
    size: np.ndarray
    spacing: float = 0.002
    points: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        c = np.asarray(self.center, dtype=np.float64).copy()
        s = np.asarray(self.size, dtype=np.float64).copy()
        if c.shape != (3,) or s.shape != (3,) or not (np.all(np.isfinite(c))
                                                        and np.all(np.isfinite(s))):
            raise ValueError("a cuboid needs a finite 3-vector center and size")
        if np.any(s <= 0):
            raise ValueError(f"cuboid edge lengths must be > 0, got {s}")
        if not (math.isfinite(self.spacing) and self.spacing > 0):
            raise ValueError(f"cuboid point spacing must be > 0, got {self.spacing}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "size", s)
        object.__setattr__(self, "points", _cuboid_surface(c, s, float(self.spacing)))

    def distance(self, positions: np.ndarray) -> np.ndarray:
        """Signed distance of each point to the box (m): negative inside."""
        d = np.abs(np.atleast_2d(positions) - self.center) - 0.5 * self.size
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
        inside = np.minimum(np.max(d, axis=1), 0.0)
        return outside + inside


@dataclass(frozen=True)
class PointCloud(Obstacle):
    """A bare obstacle point cloud (M x 3, m); its distance is to the nearest point."""

    points: np.ndarray

    def __post_init__(self) -> None:
        P = np.asarray(self.points, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) < 1 or not np.all(np.isfinite(P)):
            raise ValueError(f"a point cloud must be a finite M x 3 array, got {P.shape}")
        object.__setattr__(self, "points", P)

    def distance(self, positions: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(positions)
        return np.sqrt(np.min(np.sum((X[:, None, :] - self.points[None]) ** 2, axis=2), axis=1))


def _densify(s: np.ndarray, P: np.ndarray, R: np.ndarray, factor: int = 4):
    """Backbone samples with ``factor - 1`` linear in-betweens per interval (frames repeat)."""
    if len(s) < 2 or factor <= 1:
        return s, P, R
    t = np.linspace(0.0, 1.0, factor, endpoint=False)
    ss = (s[:-1, None] + t[None] * np.diff(s)[:, None]).ravel()
    PP = (P[:-1, None] + t[None, :, None] * np.diff(P, axis=0)[:, None]).reshape(-1, 3)
    RR = np.repeat(R[:-1], factor, axis=0)
    return np.append(ss, s[-1]), np.vstack([PP, P[-1:]]), np.concatenate([RR, R[-1:]])


def obstacle_distance(shape, obstacles: Sequence[Obstacle]) -> tuple[float, float, np.ndarray]:
    """Minimum (signed, see the module notes) distance from the backbone to the obstacles.

    Measured on the backbone samples with three linear in-betweens per interval. Returns
    ``(distance, arc_length, point)``; ``(nan, nan, nan * 3)`` without obstacles.
    """
    if not obstacles:
        return math.nan, math.nan, np.full(3, np.nan)
    s, P, _ = _densify(shape.s, shape.positions, shape.rotations)
    best = (math.inf, math.nan, np.full(3, np.nan))
    for obs in obstacles:
        d = obs.distance(P)
        j = int(np.argmin(d))
        if d[j] < best[0]:
            best = (float(d[j]), float(s[j]), P[j].copy())
    return best


def closest_obstacle_point(shape, obstacles: Sequence[Obstacle]):
    """The paper's point of interest: the backbone sample closest to the obstacle clouds.

    Nearest-neighbour search between the backbone samples (``s > 0``) and every obstacle's
    point cloud, as :class:`ctrqp.tasks.ObstacleAvoidance` does. Returns ``(distance, s,
    robot_point, obstacle_point, k, rho)`` with ``k`` the unit vector from the obstacle point
    toward the robot and ``rho = (R e3) x k`` normalised (zero if parallel); ``None``
    without obstacles.
    """
    if not obstacles:
        return None
    from scipy.spatial import cKDTree

    cand = np.flatnonzero(np.asarray(shape.s) > 0.0)
    P = np.asarray(shape.positions)[cand]
    best = None
    for obs in obstacles:
        d, idx = cKDTree(obs.points).query(P)
        j = int(np.argmin(d))
        if best is None or d[j] < best[0]:
            best = (float(d[j]), int(cand[j]), obs.points[int(idx[j])].copy())
    dist, i, o = best
    p = np.asarray(shape.positions[i]).copy()
    k = p - o
    nk = float(np.linalg.norm(k))
    k = k / nk if nk > 1e-12 else np.array([1.0, 0.0, 0.0])
    rho = np.cross(np.asarray(shape.rotations[i])[:, 2], k)
    nr = float(np.linalg.norm(rho))
    rho = rho / nr if nr > 1e-9 else np.zeros(3)
    return dist, float(shape.s[i]), p, o, k, rho


# =============================================================================== results
_ARRAY_FIELDS = ("q", "qdot", "tip", "target", "position_error", "vmi", "vmi_weighted",
                 "oriented_vmi", "oriented_cmi", "obstacle_distance", "closest_point",
                 "closest_arc_length", "n_active", "solve_time", "step_time", "alpha",
                 "residual")


@dataclass
class SimulationResult:
    """What one closed-loop run recorded; arrays have one row per completed step.

    Per step ``k`` (the state *after* the update of step ``k``): ``q``, ``qdot`` (k x 2n; the
    joint velocity applied in step k), ``tip``, ``target`` (k x 3, m), ``position_error``
    (m), ``vmi`` (tip VMI of ``Jp``), ``vmi_weighted`` (of ``Jp W^-1/2``, the joint-limit
    weighted VMI), ``oriented_vmi`` (at the point of interest along ``rho``; NaN without
    obstacles), ``oriented_cmi`` (of ``Cp[:, :3]`` along ``compliance_direction``),
    ``obstacle_distance`` (m; NaN without obstacles), ``closest_point`` (k x 3, NaN rows
    without obstacles), ``closest_arc_length``, ``active`` (names of the active constraints),
    ``n_active``, ``solve_time`` (controller time, s), ``step_time`` (whole step, s),
    ``alpha`` (null-space gain the solver used, NaN if none), ``residual`` (solver's
    equality residual). ``backbones`` (list of M x 3) and ``tip_jacobian`` (k x 3 x 2n) feed
    the rerun recording. ``index_name`` names the scenario's optimised index.
    """

    controller: str
    scenario: str
    dt: float
    q0: np.ndarray
    tip0: np.ndarray
    steps_planned: int
    index_name: str = "vmi_weighted"
    index_sense: str = "max"
    compliance_direction: np.ndarray = field(default_factory=lambda: np.array([0.0, 0, -1]))
    corners: tuple[int, ...] = ()
    q: np.ndarray = None
    qdot: np.ndarray = None
    tip: np.ndarray = None
    target: np.ndarray = None
    position_error: np.ndarray = None
    vmi: np.ndarray = None
    vmi_weighted: np.ndarray = None
    oriented_vmi: np.ndarray = None
    oriented_cmi: np.ndarray = None
    obstacle_distance: np.ndarray = None
    closest_point: np.ndarray = None
    closest_arc_length: np.ndarray = None
    n_active: np.ndarray = None
    solve_time: np.ndarray = None
    step_time: np.ndarray = None
    alpha: np.ndarray = None
    residual: np.ndarray = None
    active: list[list[str]] = field(default_factory=list)
    backbones: list[np.ndarray] = field(default_factory=list, repr=False)
    tip_jacobian: np.ndarray = field(default=None, repr=False)
    has_obstacles: bool = False
    error: str | None = None
    failed_step: int | None = None
    wall_time: float = 0.0

    # ------------------------------------------------------------------ basic properties
    @property
    def steps(self) -> int:
        """Number of completed steps."""
        return 0 if self.q is None else len(self.q)

    @property
    def completed(self) -> bool:
        """Whether every planned step ran."""
        return self.error is None and self.steps == self.steps_planned

    @property
    def index(self) -> np.ndarray:
        """The scenario's optimised index along the run (``index_name``)."""
        return getattr(self, self.index_name)

    @property
    def joint_speed(self) -> np.ndarray:
        """``max_i |q-dot_i|`` per step (rad/s and m/s mixed, as the paper's plots)."""
        if self.steps == 0:
            return np.zeros(0)
        return np.max(np.abs(self.qdot), axis=1)

    def finite(self) -> bool:
        """Whether the recorded joints, speeds, tips and errors are all finite."""
        if self.steps == 0:
            return True
        return all(bool(np.all(np.isfinite(getattr(self, name))))
                   for name in ("q", "qdot", "tip", "position_error", "vmi", "vmi_weighted",
                                "oriented_cmi"))

    # ------------------------------------------------------------------ metrics
    def metrics(self) -> dict[str, Any]:
        """Summary numbers of the run (see :func:`ctrqp.cli` ``compare``); ``None`` where a
        quantity is undefined (no step, no obstacle)."""

        def stat(fn, arr):
            arr = np.asarray(arr, dtype=float)
            arr = arr[np.isfinite(arr)]
            return float(fn(arr)) if arr.size else None

        k = self.steps
        rot = self.qdot[:, 0::2] if k else np.zeros((0, 1))
        tra = self.qdot[:, 1::2] if k else np.zeros((0, 1))
        out = {
            "controller": self.controller,
            "scenario": self.scenario,
            "steps": k,
            "steps_planned": self.steps_planned,
            "completed": self.completed,
            "error": self.error,
            "mean_position_error": stat(np.mean, self.position_error) if k else None,
            "max_position_error": stat(np.max, self.position_error) if k else None,
            "final_position_error": float(self.position_error[-1]) if k else None,
            "index_name": self.index_name,
            "index_sense": self.index_sense,
            "min_index": stat(np.min, self.index) if k else None,
            "mean_index": stat(np.mean, self.index) if k else None,
            "max_index": stat(np.max, self.index) if k else None,
            "min_vmi_weighted": stat(np.min, self.vmi_weighted) if k else None,
            "mean_vmi_weighted": stat(np.mean, self.vmi_weighted) if k else None,
            "min_obstacle_distance": (stat(np.min, self.obstacle_distance)
                                      if k and self.has_obstacles else None),
            "peak_joint_speed": float(np.max(np.abs(self.qdot))) if k else None,
            "peak_rotation_speed": float(np.max(np.abs(rot))) if k else None,
            "peak_translation_speed": float(np.max(np.abs(tra))) if k else None,
            "peak_joint_speed_step": int(np.argmax(self.joint_speed)) if k else None,
            "mean_solve_time": stat(np.mean, self.solve_time) if k else None,
            "wall_time": self.wall_time,
        }
        return out

    # ------------------------------------------------------------------ serialisation
    def to_dict(self, *, include_shapes: bool = False) -> dict[str, Any]:
        """Plain JSON-ready dict (lists, floats, ``None`` for NaN) with ``metrics``."""
        d: dict[str, Any] = {
            "controller": self.controller,
            "scenario": self.scenario,
            "dt": self.dt,
            "q0": self.q0,
            "tip0": self.tip0,
            "steps_planned": self.steps_planned,
            "index_name": self.index_name,
            "index_sense": self.index_sense,
            "compliance_direction": self.compliance_direction,
            "corners": list(self.corners),
            "has_obstacles": self.has_obstacles,
            "error": self.error,
            "failed_step": self.failed_step,
            "wall_time": self.wall_time,
            "active": self.active,
        }
        for name in _ARRAY_FIELDS:
            d[name] = getattr(self, name)
        if include_shapes:
            d["backbones"] = list(self.backbones)
            d["tip_jacobian"] = self.tip_jacobian
        d["metrics"] = self.metrics()
        return to_jsonable(d)

    def save_json(self, path: str | Path, *, include_shapes: bool = False) -> None:
        """Write :meth:`to_dict` to ``path``."""
        Path(path).write_text(json.dumps(self.to_dict(include_shapes=include_shapes), indent=1))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SimulationResult:
        """Inverse of :meth:`to_dict` (``None`` back to NaN in the arrays)."""

        def arr(x, dtype=float):
            if x is None:
                return None
            return np.array(x, dtype=object).astype(dtype) if dtype is float else np.array(
                x, dtype=dtype)

        def floats(x):
            if x is None:
                return None
            a = np.array(x, dtype=object)
            a[a == None] = np.nan  # noqa: E711 - element-wise comparison on an object array
            return a.astype(float)

        res = cls(controller=d["controller"], scenario=d["scenario"], dt=float(d["dt"]),
                  q0=floats(d["q0"]), tip0=floats(d["tip0"]),
                  steps_planned=int(d["steps_planned"]), index_name=d["index_name"],
                  index_sense=d.get("index_sense", "max"),
                  compliance_direction=floats(d["compliance_direction"]),
                  corners=tuple(d.get("corners", ())), has_obstacles=bool(d["has_obstacles"]),
                  error=d.get("error"), failed_step=d.get("failed_step"),
                  wall_time=float(d.get("wall_time", 0.0)), active=list(d.get("active", [])))
        for name in _ARRAY_FIELDS:
            if name == "n_active":
                res.n_active = arr(d[name], int)
            else:
                setattr(res, name, floats(d[name]))
        if "backbones" in d:
            res.backbones = [floats(b) for b in d["backbones"]]
            res.tip_jacobian = floats(d["tip_jacobian"])
        return res

    @classmethod
    def load_json(cls, path: str | Path) -> SimulationResult:
        """Read a file written by :meth:`save_json`."""
        return cls.from_dict(json.loads(Path(path).read_text()))


def named_results(results) -> list[tuple[str, SimulationResult]]:
    """``(name, result)`` pairs of a ``{name: result}`` map, a list of results or one result."""
    if isinstance(results, Mapping):
        return list(results.items())
    if isinstance(results, (list, tuple)):
        return [(r.controller, r) for r in results]
    return [(results.controller, results)]


def to_jsonable(x):
    """``x`` with arrays as lists, NumPy scalars as Python numbers and NaN / inf as ``None``."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    return x


# =============================================================================== solvers
def make_solver(spec: str, **options):
    """A controller from its name: ``"rr"``, ``"dls"``, ``"tsgp"`` or ``"qp"`` /
    ``"qp:<backend>"`` (any installed qpsolvers backend, e.g. ``qp:osqp``); ``options`` go to
    the solver's constructor (:func:`ctrqp.solvers.make_solver`)."""
    from ctrqp import solvers

    return solvers.make_solver(spec, **options)


# =============================================================================== the loop
StackFactory = Callable[[np.ndarray], Sequence[Any]]


def _stack_for(stack, target: np.ndarray):
    if callable(stack):
        return list(stack(target))
    out = []
    for task in stack:
        if callable(getattr(task, "set_target", None)):
            task.set_target(np.array(target))
        elif hasattr(task, "target") and dataclasses.is_dataclass(task):
            task = dataclasses.replace(task, target=np.array(target))
        elif hasattr(task, "target"):
            task.target = np.array(target)
        out.append(task)
    return out


def _active_names(active) -> list[str]:
    if active is None:
        return []
    if isinstance(active, np.ndarray) and active.dtype == bool:
        return [str(i) for i in np.flatnonzero(active)]
    if isinstance(active, dict):
        return [str(k) for k, v in active.items() if v]
    return [str(a) for a in active]


def simulate(robot, q0, trajectory: Trajectory | np.ndarray, stack, solver, *,
             dt: float = 0.5, wrench=None, obstacles: Sequence[Obstacle] = (),
             controller: str | None = None, scenario: str = "scenario",
             index: str = "vmi_weighted", index_sense: str = "max",
             compliance_direction=None, progress: bool = False,
             raise_on_failure: bool = True) -> SimulationResult:
    """Run the closed loop of the module notes and return what it recorded.

    ``stack`` is a callable ``target -> [tasks]`` (called once per step with ``p_d[k]``) or a
    list of tasks, in which any task with a ``target`` attribute is re-targeted each step.
    ``solver`` is a solver object (``solve(kin, stack, dt)``) or a name for
    :func:`make_solver`. ``wrench`` is the constant tip wrench ``[F, L]`` (world frame).
    ``index`` names the scenario's optimised index (one of :data:`INDEX_NAMES`) and
    ``index_sense`` whether it is maximised or minimised. ``compliance_direction`` is the
    ``nu`` of the recorded oriented compliance (default: the load's force direction, or -e3).

    Raises :class:`SimulationError` (with ``.step`` and the partial ``.result``) if a step
    fails and ``raise_on_failure``; otherwise returns the partial result with ``error`` set.
    """
    from ctrqp import manipulability as mp
    from ctrqp import tasks as tasks_mod
    from ctrqp.derivatives import kinematics_at
    from ctrqp.weights import joint_limit_weights

    if index not in INDEX_NAMES:
        raise ValueError(f"index must be one of {INDEX_NAMES}, got {index!r}")
    if index_sense not in ("max", "min"):
        raise ValueError(f"index_sense must be 'max' or 'min', got {index_sense!r}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    if not isinstance(trajectory, Trajectory):
        trajectory = Trajectory(np.asarray(trajectory, dtype=float))
    if isinstance(solver, str):
        controller = controller or solver
        solver = make_solver(solver)
    controller = controller or type(solver).__name__.lower()
    w = np.zeros(6) if wrench is None else np.asarray(wrench, dtype=np.float64)
    if compliance_direction is None:
        f = w[:3]
        nu = f / np.linalg.norm(f) if np.linalg.norm(f) > 0 else np.array([0.0, 0.0, -1.0])
    else:
        nu = np.asarray(compliance_direction, dtype=np.float64)
        nu = nu / np.linalg.norm(nu)
    obstacles = tuple(obstacles)
    q = robot.check_q(q0).copy()
    n_steps = len(trajectory)
    nq = robot.dof

    result = SimulationResult(controller=controller, scenario=scenario, dt=float(dt),
                              q0=q.copy(), tip0=np.full(3, np.nan), steps_planned=n_steps,
                              index_name=index, index_sense=index_sense,
                              compliance_direction=nu.copy(), corners=trajectory.corners,
                              has_obstacles=bool(obstacles))
    rec: dict[str, list] = {name: [] for name in _ARRAY_FIELDS}
    jac: list[np.ndarray] = []

    def finish(error: str | None = None, step: int | None = None) -> SimulationResult:
        for name in _ARRAY_FIELDS:
            vals = rec[name]
            if name in ("q", "qdot"):
                arr = np.array(vals, dtype=float).reshape(-1, nq)
            elif name in ("tip", "target", "closest_point"):
                arr = np.array(vals, dtype=float).reshape(-1, 3)
            elif name == "n_active":
                arr = np.array(vals, dtype=int)
            else:
                arr = np.array(vals, dtype=float)
            setattr(result, name, arr)
        result.tip_jacobian = np.array(jac, dtype=float).reshape(-1, 3, nq)
        result.error = error
        result.failed_step = step
        result.wall_time = time.perf_counter() - start
        return result

    def fail(step: int, why: str, exc: BaseException | None = None):
        where = np.round(trajectory.points[step], 6).tolist()
        msg = f"{controller}: step {step} of {n_steps} (target {where} m) failed: {why}"
        res = finish(msg, step)
        if raise_on_failure:
            err = SimulationError(msg, step=step, result=res)
            if exc is not None:
                raise err from exc
            raise err
        return res

    def evaluate(shape):
        """Indices and obstacle numbers at a solved shape."""
        closest = closest_obstacle_point(shape, obstacles)
        kin = kinematics_at(shape, points=None if closest is None else [closest[1]])
        values = dict(
            vmi=mp.vmi(kin.Jp).value,
            vmi_weighted=mp.vmi(kin.Jp, w=joint_limit_weights(robot, shape.q)).value,
            oriented_cmi=mp.oriented_cmi(kin.Cp[:, :3], nu).value,
            oriented_vmi=math.nan)
        if closest is not None:
            rho = closest[5]
            values["oriented_vmi"] = (mp.oriented_vmi(kin.point_Jp[0], rho).value
                                      if np.linalg.norm(rho) > 0 else 0.0)
        dist, s_min, p_min = obstacle_distance(shape, obstacles)
        values.update(obstacle_distance=dist, closest_point=p_min, closest_arc_length=s_min)
        return kin, values

    start = time.perf_counter()
    try:
        shape = robot.solve(q, w)
    except CtrqpError as exc:
        return fail(0, f"the start configuration has no equilibrium: {exc}", exc)
    result.tip0 = shape.tip_position

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_steps, desc=f"{scenario}/{controller}", unit="step", leave=False)
    try:
        for k in range(n_steps):
            t0 = time.perf_counter()
            target = trajectory.points[k]
            try:
                stack_k = _stack_for(stack, target)
                kin = tasks_mod.prepare(robot, q, stack_k, wrench=w, guess=shape)
                out = solver.solve(kin, stack_k, dt)
            except CtrqpError as exc:
                return fail(k, f"the controller could not answer: {type(exc).__name__}: {exc}",
                            exc)
            qdot = np.asarray(out.qdot, dtype=float)
            if qdot.shape != (nq,) or not np.all(np.isfinite(qdot)):
                return fail(k, f"the controller returned a non-finite joint velocity {qdot}")
            q_new = q + qdot * dt
            try:
                robot.check_q(q_new)
            except CtrqpError as exc:
                return fail(k, f"the update leaves the valid joint space: {exc}", exc)
            try:
                shape = robot.solve(q_new, w, guess=shape)
            except CtrqpError as exc:
                return fail(k, f"no equilibrium at the new configuration: {exc}", exc)
            try:
                kin_new, values = evaluate(shape)
            except CtrqpError as exc:
                return fail(k, f"the indices could not be evaluated: {exc}", exc)
            q = q_new
            tip = shape.tip_position
            rec["q"].append(q.copy())
            rec["qdot"].append(qdot)
            rec["tip"].append(tip)
            rec["target"].append(np.array(target))
            rec["position_error"].append(float(np.linalg.norm(tip - target)))
            for name, value in values.items():
                rec[name].append(value)
            names = _active_names(getattr(out, "active", None))
            result.active.append(names)
            rec["n_active"].append(len(names))
            rec["solve_time"].append(float(getattr(out, "solve_time", math.nan)))
            a = getattr(out, "alpha", None)
            rec["alpha"].append(math.nan if a is None else float(a))
            r = getattr(out, "residual", None)
            rec["residual"].append(math.nan if r is None else float(np.max(np.abs(r))))
            rec["step_time"].append(time.perf_counter() - t0)
            result.backbones.append(shape.positions.copy())
            jac.append(kin_new.Jp.copy())
            if bar is not None:
                bar.update(1)
                bar.set_postfix(err=f"{rec['position_error'][-1] * 1e3:.2f}mm")
    finally:
        if bar is not None:
            bar.close()
    return finish()
