"""The default layout of ctrqp's rerun recordings, and reading a layout back.

:func:`default_blueprint` arranges the entities :mod:`ctrqp.logging` writes (entity paths
per controller ``<c>``) so that opening the ``.rrd`` shows a ready layout:

* with several controllers, a first tab ``all controllers``: one 3D view overlaying every
  controller's world (backbones, tip paths, targets, obstacles, velocity ellipsoids) and the
  position errors and indices of all of them in two time-series views;
* one tab per controller: its 3D view on the left; on the right the time series of the
  position error (and the clearance, with obstacles), of its indices and of its joint
  velocities.

:func:`read_blueprint` reads the layout of an ``.rrd`` back (rerun-sdk's
``rerun.chunk.RrdReader``) as plain data, so that a test -- or a user -- can check it
without the viewer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = ["BlueprintView", "default_blueprint", "read_blueprint"]

VIEW_KINDS = {"3D": "3D", "TimeSeries": "time series"}
"""rerun's view class identifiers and the words :func:`read_blueprint` gives them."""


@dataclass(frozen=True)
class BlueprintView:
    """One view of a layout read back: its name, kind (``"3D"``, ``"time series"``), space
    origin, entity queries and the names of the containers (tabs) it sits in, outermost
    first."""

    name: str
    kind: str
    origin: str
    contents: tuple[str, ...]
    tab: str


def _controller_tab(c: str, has_obstacles: bool):
    import rerun.blueprint as rrb

    errors = [f"/{c}/metrics/position_error"]
    if has_obstacles:
        errors.append(f"/{c}/metrics/obstacle_distance")
    series = rrb.Vertical(
        rrb.TimeSeriesView(name=f"{c}: position error" + (" and clearance (m)"
                                                            if has_obstacles else " (m)"),
                           origin=f"/{c}/metrics", contents=errors),
        rrb.TimeSeriesView(name=f"{c}: indices", origin=f"/{c}/metrics",
                           contents=["+ $origin/**", "- $origin/position_error",
                                     "- $origin/obstacle_distance"]),
        rrb.TimeSeriesView(name=f"{c}: joint velocities (rad/s, m/s)",
                           origin=f"/{c}/joints/velocity"),
    )
    return rrb.Horizontal(rrb.Spatial3DView(name=f"{c}: 3D", origin=f"/{c}/world"), series,
                          column_shares=[3, 2], name=c)


def _overlay_tab(names: Sequence[str]):
    import rerun.blueprint as rrb

    return rrb.Horizontal(
        rrb.Spatial3DView(name="all controllers: 3D", origin="/",
                          contents=[f"/{c}/world/**" for c in names]),
        rrb.Vertical(
            rrb.TimeSeriesView(name="position error (m)", origin="/",
                               contents=[f"/{c}/metrics/position_error" for c in names]),
            rrb.TimeSeriesView(name="indices", origin="/",
                               contents=[f"/{c}/metrics/**" for c in names]
                               + [f"- /{c}/metrics/position_error" for c in names]
                               + [f"- /{c}/metrics/obstacle_distance" for c in names]),
        ),
        column_shares=[3, 2], name="all controllers")


def default_blueprint(names: Sequence[str], *, has_obstacles: bool = False):
    """The layout for the controllers whose entity prefixes are ``names`` (as
    :func:`ctrqp.logging.record` writes them): a ``rerun.blueprint.Blueprint``."""
    import rerun.blueprint as rrb

    if not names:
        raise ValueError("a layout needs at least one controller")
    tabs = [_controller_tab(c, has_obstacles) for c in names]
    if len(names) > 1:
        tabs.insert(0, _overlay_tab(names))
    return rrb.Blueprint(rrb.Tabs(*tabs, name="ctrqp"), rrb.TimePanel(state="collapsed"),
                         collapse_panels=False)


def _last(batch, column: str):
    values = batch.column(column).to_pylist()
    return values[-1] if values else None


def _entities(path: str | Path) -> dict[str, dict]:
    """``{entity: {column: last value}}`` of the blueprint store of ``path``."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    stores = reader.blueprints()
    if not stores:
        raise ValueError(f"{path}: the recording carries no blueprint")
    out: dict[str, dict] = {}
    for chunk in reader.stream(store=stores[0]):
        batch = chunk.to_record_batch()
        entry = out.setdefault(str(chunk.entity_path).lstrip("/"), {})
        for column in batch.schema.names:
            if ":" not in column or column.startswith("rerun."):
                continue  # indices and row ids, not blueprint components
            value = _last(batch, column)
            if value is not None:
                entry[column.split(":", 1)[1]] = value
    return out


def read_blueprint(path: str | Path) -> list[BlueprintView]:
    """The views of the default blueprint stored in the ``.rrd`` at ``path``, in layout
    order, each with the name of the tab it belongs to."""
    entities = _entities(path)
    views: list[BlueprintView] = []

    def visit(key: str, tab: str, depth: int) -> None:
        entry = entities.get(key, {})
        if key.startswith("view/"):
            query = entities.get(f"{key}/ViewContents", {}).get("query", ["$origin/**"])
            kind = entry["class_identifier"][0]
            views.append(BlueprintView(entry["display_name"][0], VIEW_KINDS.get(kind, kind),
                                       entry["space_origin"][0], tuple(query), tab))
            return
        name = (entry.get("display_name") or [""])[0]
        for child in entry.get("contents", []):
            visit(child, name if depth == 1 else tab, depth + 1)

    roots = [k for k, e in entities.items() if k.startswith("container/")
             and not any(k in (o.get("contents") or []) for o in entities.values())]
    for root in roots:
        visit(root, "", 0)
    return views
