"""Reading and validating task files (TOML) into a :class:`~ctrqp.scenario.model.Scenario`;
the file format is documented in :mod:`ctrqp.scenario`."""

from __future__ import annotations

import inspect
import re
import tomllib
from pathlib import Path

import numpy as np

from ctrqp.errors import CtrqpError, ScenarioError, SceneError
from ctrqp.indices import DEFAULT_INDEX, INDICES
from ctrqp.robot import PRESETS, Robot, Tube, preset
from ctrqp.scenario.model import ControllerSpec, Scenario, TaskSpec
from ctrqp.scenario.options import typed_options
from ctrqp.scenario.table import Table, list_of_tables
from ctrqp.scene import Capsule, Cuboid, Obstacle, PointCloud, Sphere, Trajectory, clearance
from ctrqp.solvers import SOLVERS, parse_spec
from ctrqp.tasks import optimised_index, task_types

__all__ = ["CONTROLLER_RESERVED", "load_scenario", "parse_load", "parse_robot", "parse_scenario",
           "read_scenario", "task_reserved"]

CONTROLLER_RESERVED = frozenset({"solver"})
"""Constructor parameters of a controller that a ``[[controllers]]`` entry may not set."""


def task_reserved(cls) -> set[str]:
    """Constructor parameters of a task class that its ``[[tasks]]`` entry may not set: the
    robot and the inputs the scenario provides (:attr:`~ctrqp.tasks.Task.file_inputs`)."""
    return {"robot", *cls.file_inputs}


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
    return read_scenario(Table(source, "", data), default_name)


def read_scenario(top: Table, default_name: str = "scenario") -> Scenario:
    """Validate the task file's top table ``top`` (:func:`parse_scenario` of a
    :class:`~ctrqp.scenario.table.Table`; :mod:`ctrqp.scenario.schema` passes probes)."""
    source = top.source
    if "start" not in top.data and {"samples", "grid"} & top.data.keys():
        raise top.error(None, "a map spec ([samples] or [grid], no [start]), not a task file: "
                              "run it with `ctrqp map FILE`")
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
    _check_reach(source, robot, trajectory)
    obstacles = tuple(_parse_obstacle(top.item("obstacles", i, o), tip0)
                      for i, o in enumerate(list_of_tables(top, "obstacles", [])))
    _check_clear(source, robot.solve(q0, wrench), obstacles)
    metrics = top.sub("metrics", {})
    controllers = _parse_controllers(top, source)
    tasks = _parse_tasks(top, source, controllers)
    top.done()
    if not any(t.cls.tracks_trajectory for t in tasks):
        raise ScenarioError(f"{source}: tasks: needs a task that follows the trajectory (e.g. "
                            "tip_position): the trajectory has nothing to track otherwise")
    scn = Scenario(name=name, description=description, source=source, robot=robot, q0=q0,
                   trajectory=trajectory, dt=dt, wrench=wrench, obstacles=obstacles,
                   tasks=tasks, controllers=controllers, tip0=tip0)
    # every stack built once, so bad task options fail now; "auto": the first index one climbs
    climbed = [optimised_index(scn.build_stack(c)) for c in controllers]
    index = metrics.string("index", "auto", choices=("auto", *INDICES))
    if index == "auto":
        index = next((i for i in climbed if i is not None), DEFAULT_INDEX)
    scn.index = index
    scn.index_sense = metrics.string("sense", INDICES[index].sense, choices=("max", "min"))
    scn.compliance_direction = metrics.optional_vector("compliance_direction", 3, nonzero=True)
    metrics.done()
    if index == "oriented_vmi" and not obstacles:
        raise ScenarioError(f"{source}: metrics.index: 'oriented_vmi' is measured at the point"
                            " closest to an obstacle, and the file has no obstacles")
    return scn


def _check_reach(source: str, robot: Robot, trajectory: Trajectory) -> None:
    """Refuse trajectory points no backbone can reach: farther from the base than the longest
    backbone of the joint space (``sum`` of the exposed-length bounds)."""
    reach = float(np.sum(robot.gamma_bounds[1]))
    dist = np.linalg.norm(trajectory.points, axis=1)
    far = np.flatnonzero(dist > reach)
    if far.size:
        k = int(far[0])
        raise ScenarioError(
            f"{source}: trajectory: point {k} {np.round(trajectory.points[k], 4).tolist()} m "
            f"is {dist[k]:.4g} m from the base, out of reach: the longest backbone of this "
            f"robot is {reach:.4g} m ({far.size} of {len(dist)} points are beyond it)")


def _check_clear(source: str, shape, obstacles) -> None:
    """Refuse a start configuration whose backbone is inside (or on) an obstacle."""
    for i, obstacle in enumerate(obstacles):
        dist, s, _ = clearance(shape, [obstacle])
        if dist <= 0.0:
            raise ScenarioError(
                f"{source}: obstacles[{i}]: the start configuration's backbone is inside this "
                f"obstacle (distance {dist * 1e3:.3g} mm at s = {s * 1e3:.1f} mm); move the "
                "obstacle or the start")


def _parse_robot(t: Table) -> Robot:
    max_step = t.number("max_step", None, low=0.0, low_open=True, unit="m")
    kind = t.string("preset", None, choices=tuple(PRESETS))
    tubes = t.raw("tubes", None)
    name = t.string("name", None)
    ordered = t.boolean("ordered_bases", True)
    if (kind is None) == (tubes is None):
        raise t.error(None, f"give either preset = one of {list(PRESETS)} or tubes = [...]")
    if kind is not None:
        t.done()
        robot = preset(kind) if max_step is None else preset(kind, max_step)
        return robot if ordered else Robot(robot.tubes, max_step=robot.max_step,
                                           name=robot.name, ordered_bases=False)
    if not isinstance(tubes, list) or not tubes or not all(isinstance(x, dict) for x in tubes):
        raise t.error("tubes", "must be a non-empty array of tables, innermost tube first")
    fields = ("inner_diameter", "outer_diameter", "straight_length", "curved_length",
              "curvature", "youngs_modulus", "shear_modulus", "gamma_min", "gamma_max")
    built = []
    for i, spec in enumerate(tubes):
        tt = t.item("tubes", i, spec)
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
        kwargs = {"name": name or "robot", "ordered_bases": ordered}
        if max_step is not None:
            kwargs["max_step"] = max_step
        return Robot(tuple(built), **kwargs)
    except CtrqpError as exc:
        raise ScenarioError(f"{t.source}: {t.path}: {exc}") from exc


def _parse_start(t: Table, robot) -> np.ndarray:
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


def _parse_load(t: Table) -> np.ndarray:
    force = t.vector("force", 3, np.zeros(3), unit="N")
    moment = t.vector("moment", 3, np.zeros(3), unit="N m")
    t.done()
    return np.concatenate([force, moment])


def _origin(t: Table, tip0: np.ndarray, default: str = "world") -> np.ndarray:
    origin = t.string("origin", default, choices=("tip", "world"))
    return tip0.copy() if origin == "tip" else np.zeros(3)


def _parse_trajectory(t: Table, tip0: np.ndarray) -> Trajectory:
    kind = t.string("type", choices=("square", "polyline", "line", "circle", "points"))
    o = _origin(t, tip0)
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
    elif kind == "circle":
        center = t.vector("center", 3, unit="m") + o
        axis = t.vector("axis", 3, nonzero=True)
        start = t.vector("start", 3, np.zeros(3), unit="m") + o
        n = t.integer("points", low=3)
        try:
            traj = Trajectory.circle(start, center, axis, n)
        except SceneError as exc:  # start on the axis
            raise t.error("start", str(exc)) from None
    else:
        traj = Trajectory(t.matrix("points", 3) + o, (), "points")
    repeat = t.integer("repeat", 1, low=1)
    hold = t.integer("hold", 0)
    t.done()
    traj = traj.repeated(repeat)
    if hold:
        traj = Trajectory(np.vstack([traj.points, np.repeat(traj.points[-1:], hold, axis=0)]),
                          traj.corners, traj.name)
    return traj


def _parse_obstacle(t: Table, tip0: np.ndarray) -> Obstacle:
    kind = t.string("type", choices=("cuboid", "sphere", "capsule", "points"))
    o = _origin(t, tip0)
    spacing = t.number("spacing", 0.0 if kind == "points" else 0.002, low=0.0,
                       low_open=kind != "points", unit="m")
    try:
        if kind == "cuboid":
            center = t.vector("center", 3, unit="m") + o
            size = t.vector("size", 3, unit="m")
            if np.any(size <= 0):
                raise t.error("size", f"edge lengths must be > 0 m, got {size.tolist()}")
            _check_samples(t, float(np.max(size)), spacing)
            t.done()
            return Cuboid(center, size, spacing)
        if kind == "sphere":
            center = t.vector("center", 3, unit="m") + o
            radius = t.number("radius", low=0.0, low_open=True, unit="m")
            _check_samples(t, 2.0 * radius, spacing)
            t.done()
            return Sphere(center, radius, spacing)
        if kind == "capsule":
            start, end = t.vector("start", 3, unit="m") + o, t.vector("end", 3, unit="m") + o
            radius = t.number("radius", low=0.0, low_open=True, unit="m")
            _check_samples(t, float(np.linalg.norm(end - start)) + 2.0 * radius, spacing)
            t.done()
            return Capsule(start, end, radius, spacing)
        points = t.matrix("points", 3) + o
        t.done()
        return PointCloud(points, spacing)
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise t.error(None, str(exc)) from exc


def _check_samples(t: Table, extent: float, spacing: float) -> None:
    if extent / spacing > 500:
        raise t.error("spacing", f"{spacing} m gives too many points for a {extent} m "
                                 "obstacle (> 500 per edge)")


def _parse_controllers(top: Table, source: str) -> tuple[ControllerSpec, ...]:
    entries = list_of_tables(top, "controllers", [{"type": c} for c in ("rr", "dls", "tsgp")])
    if not entries:
        raise top.error("controllers", "lists no controller")
    out: list[ControllerSpec] = []
    for i, e in enumerate(entries):
        t = top.item("controllers", i, e)
        spec = t.string("type")
        try:
            kind, backend = parse_spec(spec)
        except CtrqpError as exc:
            raise t.error("type", str(exc)) from None
        name = t.string("name", spec)
        if not re.fullmatch(r"[A-Za-z0-9_.:+-]+", name):
            raise t.error("name", f"must be letters, digits, '_', '-', '.', ':' or '+', got "
                                  f"{name!r}")
        options = typed_options(t, SOLVERS[kind], set(CONTROLLER_RESERVED), f"{kind} controller")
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


def _parse_tasks(top: Table, source: str, controllers) -> tuple[TaskSpec, ...]:
    entries = list_of_tables(top, "tasks", ...)
    if not entries:
        raise top.error("tasks", "lists no task")
    types = task_types()
    known = {c.name for c in controllers} | {c.kind for c in controllers} | set(SOLVERS)
    out: list[TaskSpec] = []
    for i, e in enumerate(entries):
        key = f"tasks[{i}]"
        t = top.item("tasks", i, e)
        ttype = t.string("type")
        if ttype not in types:
            raise t.error("type", f"unknown task type {ttype!r} (known: {sorted(types)})")
        cls = types[ttype]
        only = _task_controllers(t, known)
        options = _task_options(t, ttype, cls)
        name = str(options.get("name") or _default_name(cls, ttype, options))
        if any(s.name == name for s in out):
            raise t.error("name", f"two tasks are named {name!r}: give them distinct names")
        out.append(TaskSpec(kind=ttype, cls=cls, options=options, controllers=only, key=key,
                            name=name))
    return tuple(out)


def _task_controllers(t: Table, known: set[str]) -> tuple[str, ...] | None:
    only = t.raw("controllers", None)
    if only is None:
        return None
    if not isinstance(only, list) or not only or not all(isinstance(x, str) for x in only):
        raise t.error("controllers", f"must be a non-empty list of controller names, got "
                                     f"{only!r}")
    bad = [x for x in only if x not in known]
    if bad:
        raise t.error("controllers", f"names no listed controller: {bad}")
    return tuple(only)


def _task_options(t: Table, ttype: str, cls) -> dict:
    """The task table's keys as typed constructor options (the scenario's inputs refused)."""
    return typed_options(t, cls, task_reserved(cls), f"{ttype} task")


def _default_name(cls, ttype: str, options: dict) -> str:
    """The name a task gets without ``name = ...``: its constructor's default, else its kind
    (manipulability) or type."""
    default = inspect.signature(cls.__init__).parameters.get("name")
    if default is not None and isinstance(default.default, str):
        return default.default
    return str(options.get("kind", ttype))


def parse_robot(t: Table) -> Robot:
    """The ``[robot]`` table of a task file (``preset = ...`` or ``tubes = [...]``, with
    ``max_step``, ``name``, ``ordered_bases``), for the other kinds of files that name a
    robot (e.g. map specs, :mod:`ctrqp.batch.spec`)."""
    return _parse_robot(t)


def parse_load(t: Table) -> np.ndarray:
    """The ``[load]`` table of a task file (``force``, ``moment``) as a wrench ``[F, L]``."""
    return _parse_load(t)
