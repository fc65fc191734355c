"""What a closed-loop run recorded: :class:`SimulationResult`, its summary metrics and JSON."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ctrqp.indices import index_names

__all__ = ["INT_FIELDS", "STEP_FIELDS", "SimulationResult", "metrics_table", "named_results",
           "to_jsonable"]

STEP_FIELDS = ("q", "qdot", "tip", "target", "position_error", "obstacle_distance",
               "closest_point", "closest_arc_length", "n_active", "solve_time", "step_time",
               "alpha", "residual", "guard", "stability_index", "snap", "target_distance",
               "step_reach", "speed_ratio")
"""The per-step arrays every result has (the registered indices come on top)."""


@dataclass
class SimulationResult:
    """What one closed-loop run recorded; arrays have one row per completed step.

    Per step ``k`` (the state *after* the update of step ``k``): ``q``, ``qdot`` (k x 2n; the
    joint velocity applied in step k), ``tip``, ``target`` (k x 3, m), ``position_error``
    (m), ``obstacle_distance`` (m, signed for solids; NaN without obstacles),
    ``closest_point`` (k x 3) and ``closest_arc_length`` of the backbone point nearest the
    obstacles, ``active`` (names of the active constraints), ``n_active``, ``solve_time``
    (controller time, s), ``step_time`` (whole step, s), ``alpha`` (null-space gain the
    solver used, NaN if none), ``residual`` (solver's equality residual), ``guard`` (the
    fraction of the solver's step the joint-space guard kept: 1, or less at a guard event,
    see :mod:`ctrqp.control`), ``stability_index`` (negative eigenvalues of the second
    variation at the state: 0 on a stable equilibrium), ``snap`` (1 where the step jumped
    branch: the index changed, or the warm-started solve lost its branch),
    ``target_distance`` (m, from the previous target -- the start tip for the first -- to
    the step's target: how far the trajectory moves), ``step_reach`` (m,
    how far the tip can go in one step: a fraction of the backbone length, and with velocity
    limits the tip travel they allow), ``speed_ratio`` (largest ``|q-dot_i|`` over its
    velocity limit, 0 without limits), and every
    registered index (:mod:`ctrqp.indices`) in ``indices[name]``, also readable as an
    attribute (``result.vmi``). ``backbones`` (list of M x 3) and ``tip_jacobian``
    (k x 3 x 2n) feed the rerun recording. ``index_name`` names the scenario's optimised
    index, ``index_sense`` whether it is maximised or minimised.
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
    has_obstacles: bool = False
    arrays: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    indices: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    active: list[list[str]] = field(default_factory=list, repr=False)
    backbones: list[np.ndarray] = field(default_factory=list, repr=False)
    tip_jacobian: np.ndarray | None = field(default=None, repr=False)
    error: str | None = None
    failed_step: int | None = None
    wall_time: float = 0.0

    def __getattr__(self, name: str) -> Any:
        # per-step arrays and indices read as attributes (result.q, result.vmi)
        store = self.__dict__
        for key in ("arrays", "indices"):
            if name in store.get(key, {}):
                return store[key][name]
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")

    def __setattr__(self, name: str, value: Any) -> None:
        if name in STEP_FIELDS:
            self.arrays[name] = value
        elif name in index_names():
            self.indices[name] = value
        else:
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ basic properties
    @property
    def steps(self) -> int:
        """Number of completed steps."""
        q = self.arrays.get("q")
        return 0 if q is None else len(q)

    @property
    def completed(self) -> bool:
        """Whether every planned step ran."""
        return self.error is None and self.steps == self.steps_planned

    @property
    def index(self) -> np.ndarray:
        """The scenario's optimised index along the run (``index_name``)."""
        return self.indices[self.index_name]

    @property
    def joint_speed(self) -> np.ndarray:
        """``max_i |q-dot_i|`` per step (rad/s and m/s mixed, as the paper's plots)."""
        if self.steps == 0:
            return np.zeros(0)
        return np.max(np.abs(self.qdot), axis=1)

    def finite(self) -> bool:
        """Whether the recorded joints, speeds, tips, errors and tip indices are finite."""
        if self.steps == 0:
            return True
        names = ("q", "qdot", "tip", "position_error")
        return (all(bool(np.all(np.isfinite(self.arrays[n]))) for n in names)
                and all(bool(np.all(np.isfinite(v))) for k, v in self.indices.items()
                        if k != "oriented_vmi"))

    # ------------------------------------------------------------------ metrics
    def metrics(self) -> dict[str, Any]:
        """Summary numbers of the run (the ``ctrqp compare`` table); ``None`` where a
        quantity is undefined (no step, no obstacle)."""
        k = self.steps
        if not k:
            return {**self._labels(), **dict.fromkeys(_METRIC_KEYS)}
        rot, tra = self.qdot[:, 0::2], self.qdot[:, 1::2]
        return {
            **self._labels(),
            "mean_position_error": _stat(np.mean, self.position_error),
            "max_position_error": _stat(np.max, self.position_error),
            "final_position_error": float(self.position_error[-1]),
            "min_index": _stat(np.min, self.index),
            "mean_index": _stat(np.mean, self.index),
            "max_index": _stat(np.max, self.index),
            "min_vmi_weighted": _stat(np.min, self.indices.get("vmi_weighted", [])),
            "mean_vmi_weighted": _stat(np.mean, self.indices.get("vmi_weighted", [])),
            "min_obstacle_distance": (_stat(np.min, self.obstacle_distance)
                                      if self.has_obstacles else None),
            "peak_joint_speed": float(np.max(np.abs(self.qdot))),
            "peak_rotation_speed": float(np.max(np.abs(rot))),
            "peak_translation_speed": float(np.max(np.abs(tra))),
            "peak_joint_speed_step": int(np.argmax(self.joint_speed)),
            "mean_solve_time": _stat(np.mean, self.solve_time),
            "guard_events": int(np.count_nonzero(self.guard < 1.0)),
            "min_stability": _stat(np.min, self.indices.get("stability", [])),
            "unstable_steps": int(np.count_nonzero(self.stability_index > 0)),
            "snap_events": int(np.count_nonzero(self.snap)),
        }

    def _labels(self) -> dict[str, Any]:
        return {"controller": self.controller, "scenario": self.scenario, "steps": self.steps,
                "steps_planned": self.steps_planned, "completed": self.completed,
                "error": self.error, "index_name": self.index_name,
                "index_sense": self.index_sense, "wall_time": self.wall_time}

    # ------------------------------------------------------------------ serialisation
    def to_dict(self, *, include_shapes: bool = False) -> dict[str, Any]:
        """Plain JSON-ready dict (lists, floats, ``None`` for NaN) with ``metrics``."""
        d: dict[str, Any] = {
            "controller": self.controller, "scenario": self.scenario, "dt": self.dt,
            "q0": self.q0, "tip0": self.tip0, "steps_planned": self.steps_planned,
            "index_name": self.index_name, "index_sense": self.index_sense,
            "compliance_direction": self.compliance_direction, "corners": list(self.corners),
            "has_obstacles": self.has_obstacles, "error": self.error,
            "failed_step": self.failed_step, "wall_time": self.wall_time,
            "active": self.active, **self.arrays, **self.indices,
        }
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
        res = cls(controller=d["controller"], scenario=d["scenario"], dt=float(d["dt"]),
                  q0=_floats(d["q0"]), tip0=_floats(d["tip0"]),
                  steps_planned=int(d["steps_planned"]), index_name=d["index_name"],
                  index_sense=d.get("index_sense", "max"),
                  compliance_direction=_floats(d["compliance_direction"]),
                  corners=tuple(d.get("corners", ())), has_obstacles=bool(d["has_obstacles"]),
                  error=d.get("error"), failed_step=d.get("failed_step"),
                  wall_time=float(d.get("wall_time", 0.0)), active=list(d.get("active", [])))
        for name in STEP_FIELDS:
            res.arrays[name] = (np.array(d[name], dtype=int) if name in INT_FIELDS and name in d
                                else _floats(d[name]) if name in d
                                else _OLD_DEFAULTS[name](len(d["q"])))
        res.indices = {name: _floats(d[name]) for name in index_names() if name in d}
        if "backbones" in d:
            res.backbones = [_floats(b) for b in d["backbones"]]
            res.tip_jacobian = _floats(d["tip_jacobian"])
        return res

    @classmethod
    def load_json(cls, path: str | Path) -> SimulationResult:
        """Read a file written by :meth:`save_json`."""
        return cls.from_dict(json.loads(Path(path).read_text()))


INT_FIELDS = ("n_active", "stability_index", "snap")
"""The per-step fields stored as integers."""

_OLD_DEFAULTS: dict[str, Callable[[int], np.ndarray]] = {
    "guard": np.ones, "stability_index": lambda k: np.zeros(k, dtype=int),
    "snap": lambda k: np.zeros(k, dtype=int), "target_distance": lambda k: np.full(k, np.nan),
    "step_reach": lambda k: np.full(k, np.nan), "speed_ratio": np.zeros}
"""Values of fields that files of earlier versions lack (0.1: no guard, no stability, no
reach)."""

_METRIC_KEYS = ("mean_position_error", "max_position_error", "final_position_error",
                "min_index", "mean_index", "max_index", "min_vmi_weighted", "mean_vmi_weighted",
                "min_obstacle_distance", "peak_joint_speed", "peak_rotation_speed",
                "peak_translation_speed", "peak_joint_speed_step", "mean_solve_time",
                "guard_events", "min_stability", "unstable_steps", "snap_events")


def _stat(fn, arr) -> float | None:
    a = np.asarray(arr, dtype=float)
    a = a[np.isfinite(a)]
    return float(fn(a)) if a.size else None


def _floats(x) -> np.ndarray:
    a = np.array(x, dtype=object)
    a[a == None] = np.nan  # noqa: E711 - element-wise comparison on an object array
    return a.astype(float)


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


def _fmt(x, scale: float = 1.0, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x * scale:.{digits}f}"


def _g(x) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.4g}"


def metrics_table(metrics: dict[str, dict]) -> str:
    """The comparison table of ``{controller: metrics}`` (see :meth:`SimulationResult.metrics`),
    as ``ctrqp run`` and ``ctrqp compare`` print it."""
    cols = [("controller", 12), ("steps", 9), ("done", 5), ("mean err", 9), ("max err", 9),
            ("final err", 9), ("min index", 10), ("mean index", 10), ("min dist", 9),
            ("peak |ω|", 9), ("peak |v|", 9), ("guard", 6), ("snaps", 6), ("step ms", 8)]
    units = ["", "", "", "mm", "mm", "mm", "", "", "mm", "rad/s", "mm/s", "steps", "", ""]
    head = " ".join(f"{c:<{w}}" if i == 0 else f"{c:>{w}}" for i, (c, w) in enumerate(cols))
    unit = " ".join(f"{u:<{w}}" if i == 0 else f"{u:>{w}}"
                    for i, (u, (_, w)) in enumerate(zip(units, cols, strict=True)))
    lines = [head, unit, "-" * len(head)]
    for name, m in metrics.items():
        step_ms = (1e3 * m["wall_time"] / m["steps"]) if m.get("steps") else None
        row = [name, f"{m['steps']}/{m['steps_planned']}", "yes" if m["completed"] else "NO",
               _fmt(m["mean_position_error"], 1e3), _fmt(m["max_position_error"], 1e3),
               _fmt(m["final_position_error"], 1e3), _g(m["min_index"]), _g(m["mean_index"]),
               _fmt(m["min_obstacle_distance"], 1e3, 2), _fmt(m["peak_rotation_speed"]),
               _fmt(m["peak_translation_speed"], 1e3),
               "-" if m.get("guard_events") is None else str(m["guard_events"]),
               "-" if m.get("snap_events") is None else str(m["snap_events"]),
               _fmt(step_ms, 1.0, 1)]
        lines.append(" ".join(f"{v:<{w}}" if i == 0 else f"{v:>{w}}"
                              for i, (v, (_, w)) in enumerate(zip(row, cols, strict=True))))
    return "\n".join(lines)
