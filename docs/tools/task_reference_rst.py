"""The task-file reference as reStructuredText, generated from the parser
(:func:`ctrqp.scenario.schema.task_file_schema`), the task registry
(:func:`ctrqp.tasks.task_types`) and the controller registry (:data:`ctrqp.solvers.SOLVERS`).

The keys, their types, defaults, bounds and the variants that read them all come from the
parser; only the one-line descriptions below are written by hand, and :func:`reference_rst`
refuses to run when a key of the parser has no description or a description names a key
the parser does not read -- so the docs build (warnings are errors) fails on any drift.
"""

from __future__ import annotations

import inspect
from typing import Any

from ctrqp.scenario.schema import Key, TableSchema, entry_options, task_file_schema
from ctrqp.solvers import SOLVERS
from ctrqp.tasks import task_types

DESCRIPTIONS = {
    "name": "Name of the scenario in reports and recordings.",
    "description": "One line shown in reports.",
    "dt": "Time per trajectory point: one controller iteration per point.",
    "robot": "The robot: a preset, or its own tubes.",
    "start": "The start configuration.",
    "load": "The constant tip wrench, in the world frame.",
    "trajectory": "The points the tip tracks.",
    "obstacles": "Solids the backbone avoids.",
    "metrics": "The index reported (and optimised) for the comparison.",
    "controllers": "The controllers compared, in this order.",
    "tasks": "The task stack; each entry is a class of :mod:`ctrqp.tasks`.",
    "robot.max_step": "Largest integration step of the shooting solver.",
    "robot.preset": "A preset robot (``paper``: Table 2 of the paper); give this or ``tubes``.",
    "robot.tubes": "The tubes, innermost first; give this or ``preset``.",
    "robot.name": "Name of a robot given by its tubes.",
    "robot.ordered_bases": "Require the tube bases in order (inner tubes behind outer ones).",
    "robot.tubes.inner_diameter": "Inner diameter (m).",
    "robot.tubes.outer_diameter": "Outer diameter (m).",
    "robot.tubes.straight_length": "Length of the straight section (m).",
    "robot.tubes.curved_length": "Length of the precurved section at the distal end (m).",
    "robot.tubes.curvature": "Precurvature of the curved section (1/m).",
    "robot.tubes.youngs_modulus": "Young's modulus ``E`` (Pa).",
    "robot.tubes.shear_modulus": "Shear modulus ``G`` (Pa).",
    "robot.tubes.gamma_min": "Lower bound of the exposed length ``gamma`` (m).",
    "robot.tubes.gamma_max": "Upper bound of the exposed length ``gamma`` (m).",
    "start.q": "The joints ``[alpha_1..alpha_n, beta_1..beta_n]`` (rad, m).",
    "start.alpha": "Base rotations (rad).",
    "start.alpha_deg": "Base rotations in degrees (instead of ``alpha``).",
    "start.gamma": "Exposed lengths of the tubes beyond the next outer tube (m).",
    "load.force": "Tip force ``F``.",
    "load.moment": "Tip moment ``L``.",
    "trajectory.type": "The kind of trajectory.",
    "trajectory.origin": "``tip``: coordinates are offsets from the start configuration's tip "
                         "(under the load); ``world``: absolute.",
    "trajectory.hold": "Repeat the last point this many more times.",
    "trajectory.side": "Edge length of the square.",
    "trajectory.first": "Direction of the first edge.",
    "trajectory.second": "Direction of the second edge (perpendicular to ``first``).",
    "trajectory.start": "First point (square: the first corner; circle: the point that turns "
                        "about the axis, not itself a target).",
    "trajectory.points_per_side": "Points per edge.",
    "trajectory.vertices": "The vertices, in order.",
    "trajectory.points_per_segment": "Points per segment.",
    "trajectory.closed": "Return to the first vertex.",
    "trajectory.end": "Last point.",
    "trajectory.points": "``line``: the number of points; ``circle``: the number of points per "
                         "turn; ``points``: the points themselves.",
    "trajectory.center": "A point of the circle's axis.",
    "trajectory.axis": "Direction of the circle's axis (the path turns counter-clockwise about "
                       "it, the right-hand rule).",
    "trajectory.repeat": "Run the path this many times in a row (a closed path goes round "
                         "again).",
    "obstacles.type": "The solid (sampled on its surface into a point cloud).",
    "obstacles.origin": "As ``trajectory.origin``, for the centre / end points.",
    "obstacles.spacing": "Distance between surface samples (``points``: 0 keeps the points "
                         "as given).",
    "obstacles.center": "Centre.",
    "obstacles.size": "Edge lengths ``[x, y, z]``.",
    "obstacles.radius": "Radius.",
    "obstacles.start": "One end of the capsule's axis.",
    "obstacles.end": "The other end of the capsule's axis.",
    "obstacles.points": "The points.",
    "metrics.index": "The index of :mod:`ctrqp.indices` reported per step and compared; "
                     "``auto``: the one the first optimising task climbs "
                     "(:attr:`ctrqp.tasks.Task.recorded_index`, e.g. ``vmi`` for an unweighted "
                     "tip VMI), else ``vmi_weighted``.",
    "metrics.sense": "Whether larger is better (``max``) or smaller; default: the index's own "
                     "sense.",
    "metrics.compliance_direction": "Direction of ``oriented_cmi`` (default: the load's).",
    "controllers.type": "A solver of :data:`ctrqp.solvers.SOLVERS`, or ``qp:<backend>``.",
    "controllers.name": "Name in reports (distinct per entry).",
    "tasks.type": "A task type of :func:`ctrqp.tasks.task_types` (listed below).",
    "tasks.controllers": "A list of controller names or types: only these get the task.",
}
"""One line per key, by dotted path (``table.key``; the file's own keys bare)."""


def dotted(table: TableSchema, key: Key) -> str:
    return f"{table.path}.{key.name}" if table.path else key.name


def toml(value: Any) -> str:
    """A default as it would be written in the file."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml(v) for v in value) + "]"
    if hasattr(value, "tolist"):
        return toml(value.tolist())
    return f"{value:g}" if isinstance(value, float) else str(value)


def default_cell(key: Key) -> str:
    if key.required:
        return "required"
    if key.default is None:
        return "optional"
    if isinstance(key.default, str) and key.default.startswith(("same as ", "<")):
        return key.default.strip("<>")  # a default the parser computes
    return f"``{toml(key.default)}``"


def heading(text: str, mark: str) -> list[str]:
    return [text, mark * len(text), ""]


def list_table(header: list[str], rows: list[list[str]], widths: str) -> list[str]:
    lines = [".. list-table::", "   :header-rows: 1", f"   :widths: {widths}", ""]
    for row in [header, *rows]:
        lines.append(f"   * - {row[0] or ' '}")
        lines.extend(f"     - {cell or ' '}" for cell in row[1:])
    return [*lines, ""]


def check_descriptions(schema: list[TableSchema]) -> None:
    """Every key has a description and every description a key."""
    keys = {dotted(t, k) for t in schema for k in t.keys}
    missing, stale = sorted(keys - set(DESCRIPTIONS)), sorted(set(DESCRIPTIONS) - keys)
    if missing or stale:
        raise RuntimeError(f"task-file reference out of date: keys without a description "
                           f"{missing}, descriptions of keys the parser does not read {stale} "
                           "(docs/tools/task_reference_rst.py)")


def table_title(table: TableSchema) -> str:
    if not table.path:
        return "The file's top level"
    return f"[[{table.path}]]" if table.array else f"[{table.path}]"


def table_rst(table: TableSchema) -> list[str]:
    rows = []
    for key in table.keys:
        when = f" Read only if {key.condition}." if key.condition else ""
        rows.append([f"``{key.name}``", key.type_words, default_cell(key),
                     DESCRIPTIONS[dotted(table, key)] + when])
    return [*heading(table_title(table), "-"),
            *list_table(["Key", "Value", "Default", "Meaning"], rows, "18 27 15 40")]


def summary(cls) -> str:
    doc = inspect.getdoc(cls) or ""
    return doc.split("\n\n")[0].replace("\n", " ")


def entries_rst(title: str, registry: dict[str, type], entry: str) -> list[str]:
    lines = heading(title, "-")
    for name, cls in registry.items():
        lines += heading(f'``type = "{name}"``', "~")
        lines += [f":class:`{cls.__module__}.{cls.__qualname__}`: {summary(cls)}", ""]
        rows = [[f"``{o.name}``", o.type_words,
                 "required" if o.required else
                 ("optional" if o.default is None else f"``{toml(o.default)}``")]
                for o in entry_options(cls, entry)]
        lines += list_table(["Option", "Value", "Default"], rows, "25 50 25") if rows else [
            "No options.", ""]
    return lines


def reference_rst() -> str:
    """The reference: every table with its keys, then the options of every task type and
    controller."""
    schema = task_file_schema()
    check_descriptions(schema)
    lines: list[str] = []
    for table in schema:
        lines += table_rst(table)
    lines += entries_rst("Task types: options of a ``[[tasks]]`` entry", task_types(), "tasks")
    lines += entries_rst("Controllers: options of a ``[[controllers]]`` entry", SOLVERS,
                         "controllers")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(reference_rst())
