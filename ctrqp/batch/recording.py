"""The rerun recording of a map: the workspace point cloud (``/map/tips``, coloured by the
map's index with the viridis colour map, the index values beside it as ``/map/tips``
``AnyValues``), the failed rows' joint vectors left out, and a summary document
(``/summary``), with a default layout: the 3D view and the summary side by side."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ctrqp.batch.figure import thin
from ctrqp.batch.status import converged
from ctrqp.batch.summary import index_values

__all__ = ["MAX_RRD_POINTS", "map_blueprint", "record_map"]

MAX_RRD_POINTS = 500_000
"""Points written at most (a deterministic stride through the rows)."""


def map_blueprint(name: str):
    """The default layout of a map recording."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(name=f"{name}: workspace", origin="/map"),
        rrb.TextDocumentView(name="summary", origin="/summary"), column_shares=[3, 1]))


def _colors(values: np.ndarray) -> np.ndarray:
    from matplotlib import colormaps

    lo, hi = (float(values.min()), float(values.max())) if len(values) else (0.0, 1.0)
    unit = (values - lo) / (hi - lo) if hi > lo else np.zeros_like(values)
    return (colormaps["viridis"](unit)[:, :3] * 255).astype(np.uint8)


def record_map(arrays: dict, path: str | Path, color: str, *, name: str = "map",
               summary: dict | None = None) -> Path:
    """Write the point cloud of ``arrays`` coloured by ``color`` to the ``.rrd`` file
    ``path`` and close it; returns the path."""
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ok = converged(arrays["status"])
    tips, values = arrays["tip"][ok], index_values(arrays, color)[ok]
    keep = np.isfinite(values)
    tips, values = tips[keep], values[keep]
    pick = thin(len(tips), MAX_RRD_POINTS)
    tips, values = tips[pick], values[pick]
    rec = rr.RecordingStream("ctrqp")
    rec.send_recording_name(name)
    rec.save(str(path), default_blueprint=map_blueprint(name))
    try:
        rec.log("map", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("map/tips", rr.Points3D(tips, colors=_colors(values), radii=0.0004),
                static=True)
        rec.log("map/tips", rr.AnyValues(**{color: values}), static=True)
        text = "\n".join(f"* **{k}**: {json.dumps(v)}" for k, v in (summary or {}).items())
        rec.log("summary", rr.TextDocument(f"# {name}\n\n{text}", media_type="text/markdown"),
                static=True)
        rec.flush()
    finally:
        rec.disconnect()
    return path
