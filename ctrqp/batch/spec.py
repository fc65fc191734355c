"""Map specs: TOML files that say which robot, which configurations, which load and which
quantities a map evaluates (``ctrqp map FILE.toml``; ``tasks/workspace.toml``)::

    name = "workspace"                 # optional, default: the file's stem
    description = "..."

    [robot]                            # as in task files: preset = "paper" or tubes = [...]
    preset = "paper"

    [samples]                          # random samples of the joint space ...
    count = 100000
    seed = 0
    alpha = [-3.14159, 3.14159]        # optional ranges (rad, m)
    gamma = [0.01, 0.2]

    # [grid]                           # ... or a grid: [lo, hi, count] or a fixed value
    # alpha_1 = [-3.14159, 3.14159, 24]  # per axis (alpha_i rad, default 0; gamma_i m,
    # gamma_1 = [0.02, 0.12, 11]         # required); points outside the joint space are
    #                                    # kept and marked "outside"

    [load]                             # tip wrench (world frame), default none
    force = [0.0, 0.0, 0.0]
    moment = [0.0, 0.0, 0.0]

    [output]
    quantities = ["tip", "vmi"]        # ctrqp.batch.QUANTITIES ("tip" is always added)
    color = "vmi"                      # the scalar quantity that colours figure and recording
    start = "cold"                     # or "warm" (ctrqp.batch.kernel)
    chunk = 256                        # optional rows per chunk
    oriented_vmi = [0.0, 0.0, 1.0]     # the direction of an oriented index, when asked for

Every unknown key, wrong type or bad value raises :class:`~ctrqp.errors.ScenarioError` naming
the file, the table and the key (:mod:`ctrqp.scenario.table`).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ctrqp.batch.inputs import Grid, Samples
from ctrqp.batch.kernel import STARTS
from ctrqp.batch.quantities import QUANTITIES, check_quantities
from ctrqp.errors import BatchError, ConfigurationError, ScenarioError
from ctrqp.robot import Robot
from ctrqp.scenario.parse import parse_load, parse_robot
from ctrqp.scenario.table import Table

__all__ = ["MAX_ROWS", "MapSpec", "load_map", "parse_map"]

MAX_ROWS = 100_000_000
"""The most configurations a map may ask for."""


@dataclass(frozen=True)
class MapSpec:
    """A validated map spec: its rows (:class:`Grid` or :class:`Samples`, carrying the
    wrench), the quantities, the colouring quantity, directions, start policy and chunk."""

    name: str
    description: str
    source: str
    robot: Robot
    rows: Grid | Samples
    quantities: tuple[str, ...]
    color: str
    directions: dict[str, np.ndarray] = field(default_factory=dict)
    start: str = "cold"
    chunk: int | None = None

    @property
    def wrench(self) -> np.ndarray:
        return self.rows.wrench


def load_map(path: str | Path) -> MapSpec:
    """Read and validate a map spec (TOML)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the map spec: {exc.strerror or exc}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from exc
    return parse_map(data, source=str(path), default_name=path.stem)


def _range(t: Table, name: str, default):
    if not t.has(name):
        return default
    lo, hi = t.vector(name, 2)
    if not lo < hi:
        raise t.error(name, f"must be [low, high] with low < high, got {[lo, hi]}")
    return float(lo), float(hi)


def _samples(t: Table, robot: Robot, wrench: np.ndarray) -> Samples:
    count = t.integer("count", low=1)
    if count > MAX_ROWS:
        raise t.error("count", f"must be at most {MAX_ROWS}, got {count}")
    seed = t.integer("seed", 0)
    alpha = _range(t, "alpha", (-np.pi, np.pi))
    gamma = _range(t, "gamma", None)
    t.done()
    try:
        robot.random_q(np.random.default_rng(seed), gamma_range=gamma, alpha_range=alpha)
    except ConfigurationError as exc:  # nothing to sample in the ranges
        raise t.error("gamma", str(exc)) from exc
    return Samples(robot, count, seed, alpha, gamma, wrench)


def _axis(t: Table, name: str, default, unit: str) -> np.ndarray:
    if not t.has(name):
        if default is None:
            raise t.error(name, f"missing (required): a value ({unit}) or [low, high, count]")
        return np.array([default])
    value = t.data.get(name)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return np.array([t.number(name, unit=unit)])
    lo, hi, count = t.vector(name, 3, unit=unit)
    if not (count >= 1 and count == int(count)) or (count > 1 and not lo < hi):
        raise t.error(name, f"must be [low, high, count] with low < high and a whole count "
                            f">= 1, got {[lo, hi, count]}")
    return np.linspace(lo, hi, int(count))


def _grid(t: Table, robot: Robot, wrench: np.ndarray) -> Grid:
    axes = []
    for i in range(1, robot.n + 1):
        axes.append(_axis(t, f"alpha_{i}", 0.0, "rad"))
        axes.append(_axis(t, f"gamma_{i}", None, "m"))
    t.done()
    size = int(np.prod([len(a) for a in axes]))
    if size > MAX_ROWS:
        raise t.error(None, f"{size} grid points: at most {MAX_ROWS}")
    return Grid(robot, tuple(axes), wrench)


def _output(t: Table, source: str) -> tuple[tuple[str, ...], str, dict, str, int | None]:
    names = t.raw("quantities", ["tip"])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise t.error("quantities", f"must be a list of names of {list(QUANTITIES)}")
    names = ["tip", *[n for n in names if n != "tip"]]
    color = t.string("color", names[1] if len(names) > 1 else "tip")
    start = t.string("start", "cold", choices=STARTS)
    chunk = t.integer("chunk", None, low=1)
    directions = {n: t.vector(n, 3, nonzero=True) for n in ("oriented_vmi", "oriented_cmi")
                  if t.has(n)}
    t.done()
    try:
        quantities, dirs = check_quantities(names, directions)
    except BatchError as exc:
        raise ScenarioError(f"{source}: output: {exc}") from exc
    if color != "tip" and (color not in quantities or QUANTITIES[color].shape(1) != ()):
        raise t.error("color", f"must be one of the scalar quantities asked for "
                               f"{[n for n in quantities if QUANTITIES[n].shape(1) == ()]}, "
                               f"or 'tip' (the height), got {color!r}")
    return quantities, color, dirs, start, chunk


def parse_map(data: dict, *, source: str = "<map>", default_name: str = "map") -> MapSpec:
    """Validate a map spec given as a dict (the parsed TOML)."""
    top = Table(source, "", data)
    if "start" in top.data and not {"samples", "grid"} & top.data.keys():
        raise top.error(None, "a task file ([start], no [samples] or [grid]), not a map spec: "
                              "run it with `ctrqp run FILE`")
    name = top.string("name", default_name)
    description = top.string("description", "")
    robot = parse_robot(top.sub("robot", {"preset": "paper"}))
    wrench = parse_load(top.sub("load", {}))
    if top.has("samples") == top.has("grid"):
        raise top.error(None, "give either a [samples] or a [grid] table")
    rows = (_samples(top.sub("samples"), robot, wrench) if top.has("samples")
            else _grid(top.sub("grid"), robot, wrench))
    quantities, color, dirs, start, chunk = _output(top.sub("output", {}), source)
    top.done()
    return MapSpec(name, description, source, robot, rows, quantities, color, dirs, start,
                   chunk)
