"""Declarative scenarios: TOML task files -> robot, start, trajectory, load, obstacles, task
stack and the controllers to compare.

A file (see ``tasks/*.toml`` for the paper's three scenarios)::

    name = "square"                    # optional, default: the file's stem
    description = "..."
    dt = 0.5                           # s per trajectory point (one controller iteration)

    [robot]                            # preset = "paper" (Table 2), or tubes = [{...}, ...]
    preset = "paper"

    [start]                            # alpha (rad) or alpha_deg, and gamma (m); or q
    alpha_deg = [0, 120, -60]
    gamma = [0.08, 0.08, 0.06]

    [trajectory]                       # square | polyline | line | points
    type = "square"
    origin = "tip"                     # coordinates relative to the start tip, or "world"
    side = 0.03
    first = [1, 0, 0]                  # direction of the first edge, then of the second
    second = [0, 1, 0]
    points_per_side = 20

    [load]                             # constant tip wrench (world frame)
    force = [0, 0, -0.25]
    moment = [0, 0, 0]

    [[obstacles]]                      # cuboid (solid box, sampled on its surface) | points
    type = "cuboid"
    center = [0.0, 0.0, 0.1]
    size = [0.01, 0.01, 0.01]
    spacing = 0.002
    origin = "world"

    [[tasks]]                          # any ctrqp.tasks class, snake_case: tip_position,
    type = "tip_position"              # joint_limits, manipulability, obstacle_avoidance,
    gain = 1.0                         # body_velocity, velocity_limits; other keys are
                                       # the class's keyword arguments
    [[tasks]]
    type = "manipulability"
    kind = "vmi"
    weighted = true
    gain = 5.0
    controllers = ["tsgp", "qp"]       # optional: only these controllers get the task

    [metrics]
    index = "vmi_weighted"             # the optimised index: vmi | vmi_weighted |
    sense = "max"                      #   oriented_vmi | oriented_cmi; max or min

    [[controllers]]                    # compared in this order
    type = "rr"                        # rr | dls | tsgp | qp | qp:<backend>
    [[controllers]]
    type = "dls"
    damping = 0.001                    # other keys: the solver's keyword arguments
    name = "dls"                       # optional (default: type)

Conventions: SI units; ``origin = "tip"`` makes trajectory coordinates (and obstacle centres
with ``origin = "tip"``) offsets from the tip of the start configuration under the load.
``tip_position`` tasks get their target from the trajectory every step; ``joint_limits``
and ``obstacle_avoidance`` get the robot and the obstacle cloud from the file; a
``manipulability`` task may name an ``obstacle_avoidance`` task by its ``name`` in
``obstacle = "..."``. Every unknown key, wrong type or bad value raises
:class:`~ctrqp.errors.ScenarioError` naming the file, the key and the reason.
"""

from __future__ import annotations

import inspect
import math
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ctrqp.errors import CtrqpError, ScenarioError
from ctrqp.simulation import (
    INDEX_NAMES,
    Cuboid,
    Obstacle,
    PointCloud,
    SimulationResult,
    Trajectory,
    make_solver,
    simulate,
)

__all__ = [
    "ControllerSpec",
    "Scenario",
    "TaskSpec",
    "controller_kind",
    "load_scenario",
    "parse_scenario",
    "task_types",
]

CONTROLLER_KINDS = ("rr", "dls", "tsgp", "qp")


# =============================================================================== helpers
class _Table:
    """A TOML table being consumed key by key; leftovers are errors."""

    def __init__(self, source: str, path: str, data: Any):
        self.source = source
        self.path = path
        if not isinstance(data, dict):
            raise ScenarioError(f"{source}: {path or 'file'}: must be a table, got "
                                f"{type(data).__name__}")
        self.data = dict(data)

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str | None, reason: str) -> ScenarioError:
        where = self.key(name) if name is not None else (self.path or "file")
        return ScenarioError(f"{self.source}: {where}: {reason}")

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = ...) -> Any:
        if name not in self.data:
            if default is ...:
                raise self.error(name, "missing (required)")
            return default
        return self.data.pop(name)

    def _given(self, name: str, default: Any) -> tuple[bool, Any]:
        """``(True, value)`` when the key is present (popped), ``(False, default)`` else."""
        if name in self.data:
            return True, self.data.pop(name)
        if default is ...:
            raise self.error(name, "missing (required)")
        return False, default

    def sub(self, name: str, default: Any = ...) -> _Table | None:
        value = self.raw(name, default)
        if value is None:
            return None
        return _Table(self.source, self.key(name), value)

    def string(self, name: str, default: Any = ..., choices: Sequence[str] | None = None):
        given, value = self._given(name, default)
        if not given:
            return value
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(name, f"must be one of {list(choices)}, got {value!r}")
        return value

    def boolean(self, name: str, default: Any = ...):
        given, value = self._given(name, default)
        if given and not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {value!r}")
        return value

    def number(self, name: str, default: Any = ..., *, low: float | None = None,
               low_open: bool = False, high: float | None = None, unit: str = ""):
        given, value = self._given(name, default)
        if not given:
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"must be a number{_unit(unit)}, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise self.error(name, f"must be finite, got {value!r}")
        if low is not None and (x < low or (low_open and x == low)):
            raise self.error(name, f"must be {'>' if low_open else '>='} {low}{_unit(unit)}, "
                                   f"got {value!r}")
        if high is not None and x > high:
            raise self.error(name, f"must be <= {high}{_unit(unit)}, got {value!r}")
        return x

    def integer(self, name: str, default: Any = ..., *, low: int = 0):
        given, value = self._given(name, default)
        if not given:
            return value
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {value!r}")
        if value < low:
            raise self.error(name, f"must be >= {low}, got {value!r}")
        return value

    def vector(self, name: str, size: int | None = None, default: Any = ..., *,
               nonzero: bool = False, unit: str = "") -> np.ndarray | None:
        given, value = self._given(name, default)
        if not given:
            return None if value is None else np.asarray(value, dtype=float)
        arr = _numbers(value)
        if arr is None or arr.ndim != 1:
            raise self.error(name, f"must be a list of numbers{_unit(unit)}, got {value!r}")
        if size is not None and arr.shape != (size,):
            raise self.error(name, f"must have {size} entries, got {len(arr)}")
        if not np.all(np.isfinite(arr)):
            raise self.error(name, f"must be finite, got {value!r}")
        if nonzero and not np.linalg.norm(arr) > 0:
            raise self.error(name, "must be a non-zero vector")
        return arr

    def matrix(self, name: str, columns: int, default: Any = ...) -> np.ndarray | None:
        given, value = self._given(name, default)
        if not given:
            return value
        arr = _numbers(value)
        if arr is None or arr.ndim != 2 or arr.shape[1] != columns or arr.shape[0] < 1:
            raise self.error(name, f"must be a non-empty list of {columns}-vectors, got "
                                   f"{value!r}")
        if not np.all(np.isfinite(arr)):
            raise self.error(name, "must be finite")
        return arr

    def done(self) -> None:
        if self.data:
            keys = sorted(self.data)
            raise self.error(keys[0], f"unknown key (allowed here: see ctrqp.scenario); "
                                      f"unknown: {', '.join(self.key(k) for k in keys)}")


def _unit(unit: str) -> str:
    return f" ({unit})" if unit else ""


def _numbers(value) -> np.ndarray | None:
    def ok(v):
        if isinstance(v, list):
            return all(ok(x) for x in v)
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if not isinstance(value, list) or not ok(value):
        return None
    try:
        return np.array(value, dtype=float)
    except ValueError:  # ragged
        return None


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def task_types() -> dict[str, type]:
    """Task classes by their file name: the snake_case of every :class:`ctrqp.tasks.Task`
    subclass that :mod:`ctrqp.tasks` exports (``TipPosition`` -> ``tip_position``)."""
    from ctrqp import tasks

    out = {}
    for attr in getattr(tasks, "__all__", dir(tasks)):
        obj = getattr(tasks, attr, None)
        if isinstance(obj, type) and issubclass(obj, tasks.Task) and obj is not tasks.Task:
            out[_snake(attr)] = obj
    return out


def controller_kind(spec: str) -> tuple[str, str]:
    """``"qp:osqp"`` -> ``("qp", "osqp")``; ``"tsgp"`` -> ``("tsgp", "")``. Raises
    ``ValueError`` for an unknown controller."""
    kind, _, backend = spec.strip().lower().partition(":")
    if kind not in CONTROLLER_KINDS or (backend and kind != "qp"):
        raise ValueError(f"unknown controller {spec!r}: use rr, dls, tsgp, qp or qp:<backend>")
    return kind, backend


# =============================================================================== specs
@dataclass(frozen=True)
class TaskSpec:
    """One ``[[tasks]]`` entry: the class, its keyword arguments and the controllers it is
    given to (``None``: all)."""

    type: str
    cls: type
    options: dict[str, Any]
    controllers: tuple[str, ...] | None
    key: str
    name: str

    def applies_to(self, controller: ControllerSpec) -> bool:
        if self.controllers is None:
            return True
        return controller.name in self.controllers or controller.kind in self.controllers


@dataclass(frozen=True)
class ControllerSpec:
    """One ``[[controllers]]`` entry. ``kind`` is rr / dls / tsgp / qp, ``backend`` the QP
    backend ('' for the default), ``name`` the key in reports."""

    name: str
    kind: str
    backend: str
    options: dict[str, Any]

    @property
    def spec(self) -> str:
        return f"{self.kind}:{self.backend}" if self.backend else self.kind

    def make(self):
        """A fresh solver object."""
        return make_solver(self.spec, **self.options)


@dataclass
class Scenario:
    """A parsed task file; :meth:`run` and :meth:`compare` execute it."""

    name: str
    description: str
    source: str
    robot: Any
    q0: np.ndarray
    trajectory: Trajectory
    dt: float
    wrench: np.ndarray
    obstacles: tuple[Obstacle, ...]
    tasks: tuple[TaskSpec, ...]
    controllers: tuple[ControllerSpec, ...]
    index: str = "vmi_weighted"
    index_sense: str = "max"
    compliance_direction: np.ndarray | None = None
    tip0: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))

    # ------------------------------------------------------------------ building
    @property
    def obstacle_cloud(self) -> np.ndarray | None:
        """All obstacle points stacked (M x 3), or ``None``."""
        if not self.obstacles:
            return None
        return np.vstack([o.points for o in self.obstacles])

    def controller(self, name: str | None = None) -> ControllerSpec:
        """The controller named ``name`` (or of that kind / spec); the first TSGP (else the
        first listed) when ``None``. An unlisted valid spec (e.g. ``"qp:clarabel"``) gives a
        controller with default options."""
        if name is None:
            for c in self.controllers:
                if c.kind == "tsgp":
                    return c
            return self.controllers[0]
        for attr in ("name", "spec", "kind"):
            for c in self.controllers:
                if getattr(c, attr) == name:
                    return c
        kind, backend = controller_kind(name)
        # a QP with another backend: reuse the listed QP's options
        for c in self.controllers:
            if c.kind == kind:
                return ControllerSpec(name=name, kind=kind, backend=backend, options=c.options)
        return ControllerSpec(name=name, kind=kind, backend=backend, options={})

    def build_stack(self, controller: ControllerSpec | str | None = None) -> list:
        """Fresh task objects for ``controller`` (tip targets are set by the simulation)."""
        if not isinstance(controller, ControllerSpec):
            controller = self.controller(controller)
        built: dict[str, Any] = {}
        stack = []
        for spec in self.tasks:
            task = _instantiate(self, spec, built)
            built[spec.name] = task
            if spec.applies_to(controller):
                stack.append(task)
        return stack

    # ------------------------------------------------------------------ running
    def run(self, controller: ControllerSpec | str | None = None, *, progress: bool = False,
            raise_on_failure: bool = True) -> SimulationResult:
        """Simulate one controller from the start configuration."""
        if not isinstance(controller, ControllerSpec):
            controller = self.controller(controller)
        try:
            solver = controller.make()
        except (CtrqpError, TypeError, ValueError) as exc:
            raise ScenarioError(f"{self.source}: controllers: cannot build {controller.name!r}:"
                                f" {exc}") from exc
        return simulate(self.robot, self.q0, self.trajectory, self.build_stack(controller),
                        solver, dt=self.dt, wrench=self.wrench, obstacles=self.obstacles,
                        controller=controller.name, scenario=self.name, index=self.index,
                        index_sense=self.index_sense,
                        compliance_direction=self.compliance_direction, progress=progress,
                        raise_on_failure=raise_on_failure)

    def compare(self, controllers: Sequence[str] | None = None, *,
                progress: bool = False) -> dict[str, SimulationResult]:
        """Run every listed controller (or those named) from the same start. A run that
        fails is kept with ``completed = False`` and its ``error``."""
        specs = (self.controllers if controllers is None
                 else tuple(self.controller(c) for c in controllers))
        return {c.name: self.run(c, progress=progress, raise_on_failure=False) for c in specs}


def _instantiate(scn: Scenario, spec: TaskSpec, built: dict[str, Any]):
    kwargs = dict(spec.options)
    params = inspect.signature(spec.cls.__init__).parameters
    if "robot" in params:
        kwargs["robot"] = scn.robot
    if "obstacles" in params and "obstacles" not in kwargs:
        kwargs["obstacles"] = scn.obstacle_cloud
    if spec.cls.__name__ == "TipPosition":
        kwargs.setdefault("target", None)
    if isinstance(kwargs.get("obstacle"), str):
        ref = kwargs["obstacle"]
        if ref not in built:
            raise ScenarioError(f"{scn.source}: {spec.key}.obstacle: no earlier task named "
                                f"{ref!r} (define the obstacle_avoidance task first)")
        kwargs["obstacle"] = built[ref]
    try:
        return spec.cls(**kwargs)
    except (CtrqpError, TypeError, ValueError) as exc:
        raise ScenarioError(f"{scn.source}: {spec.key}: invalid {spec.type} task: {exc}"
                            ) from exc


# =============================================================================== parsing
def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a task file (TOML)."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"{source}: cannot read the task file: {exc.strerror or exc}"
                            ) from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from exc
    return parse_scenario(data, source=source, default_name=path.stem)


def parse_scenario(data: dict, *, source: str = "<scenario>",
                   default_name: str = "scenario") -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML)."""
    top = _Table(source, "", data)
    name = top.string("name", default_name)
    description = top.string("description", "")
    dt = top.number("dt", 0.5, low=0.0, low_open=True, unit="s")
    robot = _parse_robot(top.sub("robot", {"preset": "paper"}))
    q0 = _parse_start(top.sub("start"), robot)
    wrench = _parse_load(top.sub("load", {}))

    try:
        tip0 = robot.solve(q0, wrench).tip_position
    except CtrqpError as exc:
        raise ScenarioError(f"{source}: start: the start configuration has no equilibrium "
                            f"under the load: {exc}") from exc

    trajectory = _parse_trajectory(top.sub("trajectory"), tip0)
    obstacles = tuple(_parse_obstacle(_Table(source, f"obstacles[{i}]", o), tip0)
                      for i, o in enumerate(_list_of_tables(top, "obstacles", [])))
    metrics = top.sub("metrics", {})
    index = metrics.string("index", "vmi_weighted", choices=INDEX_NAMES)
    sense = metrics.string("sense", "min" if index == "oriented_cmi" else "max",
                           choices=("max", "min"))
    nu = metrics.vector("compliance_direction", 3, None, nonzero=True)
    metrics.done()

    controllers = _parse_controllers(top, source)
    tasks = _parse_tasks(top, source, controllers)
    top.done()
    if not any(t.cls.__name__ == "TipPosition" for t in tasks):
        raise ScenarioError(f"{source}: tasks: needs a tip_position task (the trajectory has "
                            "nothing to track otherwise)")
    scn = Scenario(name=name, description=description, source=source, robot=robot, q0=q0,
                   trajectory=trajectory, dt=dt, wrench=wrench, obstacles=obstacles,
                   tasks=tasks, controllers=controllers, index=index, index_sense=sense,
                   compliance_direction=nu, tip0=tip0)
    if index == "oriented_vmi" and not obstacles:
        raise ScenarioError(f"{source}: metrics.index: 'oriented_vmi' is measured at the point"
                            " closest to an obstacle, and the file has no obstacles")
    for c in controllers:  # build every stack once so bad task options fail now
        scn.build_stack(c)
    return scn


def _list_of_tables(top: _Table, name: str, default) -> list:
    value = top.raw(name, default)
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise top.error(name, f"must be an array of tables ([[{name}]]), got {value!r}")
    return value


def _parse_robot(t: _Table):
    from ctrqp.robot import Robot, Tube, paper_robot

    max_step = t.number("max_step", None, low=0.0, low_open=True, unit="m")
    preset = t.string("preset", None)
    tubes = t.raw("tubes", None)
    name = t.string("name", None)
    if (preset is None) == (tubes is None):
        raise t.error(None, "give either preset = \"paper\" or tubes = [...]")
    if preset is not None:
        t.done()
        if preset != "paper":
            raise ScenarioError(f"{t.source}: {t.key('preset')}: unknown preset {preset!r} "
                                "(available: 'paper')")
        return paper_robot() if max_step is None else paper_robot(max_step)
    if not isinstance(tubes, list) or not tubes or not all(isinstance(x, dict) for x in tubes):
        raise t.error("tubes", "must be a non-empty array of tables, innermost tube first")
    fields = ("inner_diameter", "outer_diameter", "straight_length", "curved_length",
              "curvature", "youngs_modulus", "shear_modulus", "gamma_min", "gamma_max")
    built = []
    for i, spec in enumerate(tubes):
        tt = _Table(t.source, t.key(f"tubes[{i}]"), spec)
        kwargs = {}
        for f in fields:
            required = f not in ("gamma_min", "gamma_max")
            if required or tt.has(f):
                kwargs[f] = tt.number(f, ...)
        tt.done()
        try:
            built.append(Tube(**kwargs))
        except CtrqpError as exc:
            raise ScenarioError(f"{t.source}: {t.key(f'tubes[{i}]')}: {exc}") from exc
    t.done()
    try:
        kwargs = {"name": name or "robot"}
        if max_step is not None:
            kwargs["max_step"] = max_step
        return Robot(tuple(built), **kwargs)
    except CtrqpError as exc:
        raise ScenarioError(f"{t.source}: {t.path}: {exc}") from exc


def _parse_start(t: _Table, robot) -> np.ndarray:
    n = robot.n
    if t.has("q"):
        q = t.vector("q", robot.dof, unit="rad, m")
        t.done()
        try:
            return robot.check_q(q, strict=True)
        except CtrqpError as exc:
            raise ScenarioError(f"{t.source}: {t.key('q')}: {exc}") from exc
    if t.has("alpha") and t.has("alpha_deg"):
        raise t.error("alpha_deg", "give alpha (rad) or alpha_deg, not both")
    if t.has("alpha_deg"):
        alpha = np.deg2rad(t.vector("alpha_deg", n, unit="degrees"))
        akey = "alpha_deg"
    else:
        alpha = t.vector("alpha", n, unit="rad")
        akey = "alpha"
    gamma = t.vector("gamma", n, unit="m")
    t.done()
    try:
        return robot.q_from(alpha, gamma, strict=True)
    except CtrqpError as exc:
        raise ScenarioError(f"{t.source}: {t.path}: {akey} / gamma: {exc}") from exc


def _parse_load(t: _Table) -> np.ndarray:
    force = t.vector("force", 3, np.zeros(3), unit="N")
    moment = t.vector("moment", 3, np.zeros(3), unit="N m")
    t.done()
    return np.concatenate([force, moment])


def _origin(t: _Table, tip0: np.ndarray, default: str = "world") -> np.ndarray:
    origin = t.string("origin", default, choices=("tip", "world"))
    return tip0.copy() if origin == "tip" else np.zeros(3)


def _parse_trajectory(t: _Table, tip0: np.ndarray) -> Trajectory:
    kind = t.string("type", choices=("square", "polyline", "line", "points"))
    o = _origin(t, tip0)
    hold = t.integer("hold", 0)
    if kind == "square":
        side = t.number("side", low=0.0, low_open=True, unit="m")
        first = t.vector("first", 3, nonzero=True)
        second = t.vector("second", 3, nonzero=True)
        start = t.vector("start", 3, np.zeros(3), unit="m") + o
        n = t.integer("points_per_side", low=1)
        e1, e2 = first / np.linalg.norm(first), second / np.linalg.norm(second)
        if abs(float(e1 @ e2)) > 1e-9:
            raise t.error("second", "must be perpendicular to first (a square)")
        vertices = [start, start + side * e1, start + side * (e1 + e2), start + side * e2]
        traj = Trajectory.polyline(vertices, n, closed=True)
        traj = Trajectory(traj.points, traj.corners, "square")
    elif kind == "polyline":
        vertices = t.matrix("vertices", 3) + o
        n = t.integer("points_per_segment", low=1)
        closed = t.boolean("closed", False)
        if len(vertices) < 2:
            raise t.error("vertices", "needs at least two vertices")
        traj = Trajectory.polyline(vertices, n, closed=closed)
    elif kind == "line":
        start = t.vector("start", 3, np.zeros(3), unit="m") + o
        end = t.vector("end", 3, unit="m") + o
        n = t.integer("points", low=1)
        if not np.linalg.norm(end - start) > 0:
            raise t.error("end", "must differ from start")
        traj = Trajectory.line(start, end, n)
    else:
        traj = Trajectory(t.matrix("points", 3) + o, (), "points")
    t.done()
    if hold:
        traj = Trajectory(np.vstack([traj.points, np.repeat(traj.points[-1:], hold, axis=0)]),
                          traj.corners, traj.name)
    return traj


def _parse_obstacle(t: _Table, tip0: np.ndarray) -> Obstacle:
    kind = t.string("type", choices=("cuboid", "points"))
    o = _origin(t, tip0)
    try:
        if kind == "cuboid":
            center = t.vector("center", 3, unit="m") + o
            size = t.vector("size", 3, unit="m")
            if np.any(size <= 0):
                raise t.error("size", f"edge lengths must be > 0 m, got {size.tolist()}")
            spacing = t.number("spacing", 0.002, low=0.0, low_open=True, unit="m")
            if np.max(size) / spacing > 500:
                raise t.error("spacing", f"{spacing} m gives too many points for a "
                                         f"{np.max(size)} m box (> 500 per edge)")
            t.done()
            return Cuboid(center, size, spacing)
        points = t.matrix("points", 3) + o
        t.done()
        return PointCloud(points)
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise t.error(None, str(exc)) from exc


def _parse_controllers(top: _Table, source: str) -> tuple[ControllerSpec, ...]:
    entries = _list_of_tables(top, "controllers", [{"type": c} for c in ("rr", "dls", "tsgp")])
    if not entries:
        raise top.error("controllers", "lists no controller")
    out: list[ControllerSpec] = []
    for i, e in enumerate(entries):
        t = _Table(source, f"controllers[{i}]", e)
        spec = t.string("type")
        try:
            kind, backend = controller_kind(spec)
        except ValueError as exc:
            raise t.error("type", str(exc)) from None
        name = t.string("name", spec)
        if not re.fullmatch(r"[A-Za-z0-9_.:+-]+", name):
            raise t.error("name", f"must be letters, digits, '_', '-', '.', ':' or '+', got "
                                  f"{name!r}")
        options = dict(t.data)
        t.data.clear()
        if any(c.name == name for c in out):
            raise t.error("name", f"{name!r} is listed twice (give one a distinct name)")
        spec_obj = ControllerSpec(name=name, kind=kind, backend=backend, options=options)
        try:
            spec_obj.make()
        except (CtrqpError, TypeError, ValueError) as exc:
            raise ScenarioError(f"{source}: controllers[{i}]: cannot build a {spec} "
                                f"controller with {options}: {exc}") from exc
        out.append(spec_obj)
    return tuple(out)


def _parse_tasks(top: _Table, source: str, controllers) -> tuple[TaskSpec, ...]:
    entries = _list_of_tables(top, "tasks", ...)
    if not entries:
        raise top.error("tasks", "lists no task")
    types = task_types()
    known_names = {c.name for c in controllers} | {c.kind for c in controllers} | set(
        CONTROLLER_KINDS)
    out: list[TaskSpec] = []
    for i, e in enumerate(entries):
        key = f"tasks[{i}]"
        t = _Table(source, key, e)
        ttype = t.string("type")
        if ttype not in types:
            raise t.error("type", f"unknown task type {ttype!r} (known: {sorted(types)})")
        cls = types[ttype]
        only = t.raw("controllers", None)
        if only is not None:
            if (not isinstance(only, list) or not only
                    or not all(isinstance(x, str) for x in only)):
                raise t.error("controllers", f"must be a non-empty list of controller names, "
                                             f"got {only!r}")
            bad = [x for x in only if x not in known_names]
            if bad:
                raise t.error("controllers", f"names no listed controller: {bad}")
            only = tuple(only)
        params = inspect.signature(cls.__init__).parameters
        injected = {"self", "robot"} | ({"obstacles"} if "obstacles" in params else set())
        if cls.__name__ == "TipPosition":
            injected.add("target")
        accepts_kwargs = any(p.kind is p.VAR_KEYWORD for p in params.values())
        options = {}
        for k in list(t.data):
            if k in injected:
                raise t.error(k, f"is set by the scenario for a {ttype} task; remove it")
            if k not in params and not accepts_kwargs:
                allowed = sorted(p for p in params if p not in injected
                                 and params[p].kind not in (params[p].VAR_POSITIONAL,
                                                            params[p].VAR_KEYWORD))
                raise t.error(k, f"unknown option of a {ttype} task (allowed: "
                                 f"{', '.join([*allowed, 'controllers'])})")
            options[k] = t.raw(k)
        name = options.get("name")
        if name is None:
            default = params.get("name")
            name = default.default if default is not None and isinstance(default.default, str)\
                else None
            if name is None:
                name = options.get("kind", ttype) if ttype == "manipulability" else ttype
        if any(s.name == name for s in out):
            raise t.error("name", f"two tasks are named {name!r}: give them distinct names")
        out.append(TaskSpec(type=ttype, cls=cls, options=options, controllers=only, key=key,
                            name=str(name)))
    return tuple(out)

