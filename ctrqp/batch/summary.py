"""Figures of merit of a map: the workspace volume of its tip cloud (the volume of its convex
hull: it converges from below as samples are added, unlike a count of occupied voxels, which
grows with the number of samples) and the statistics of an index over the rows that have an
equilibrium."""

from __future__ import annotations

import numpy as np

from ctrqp.batch.status import converged, status_counts

__all__ = ["index_values", "summarize", "workspace_volume"]


def workspace_volume(tips: np.ndarray) -> float:
    """Volume (m^3) of the convex hull of the tips ``tips`` (N x 3; rows with NaN ignored;
    0 for fewer than four points or a flat cloud)."""
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(tips, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 4:
        return 0.0
    try:
        return float(ConvexHull(pts).volume)
    except QhullError:  # all points on a plane or a line
        return 0.0


def index_values(arrays: dict, color: str) -> np.ndarray:
    """The colouring values of every row: the quantity ``color``, or the tip height for
    ``"tip"``."""
    return arrays["tip"][:, 2] if color == "tip" else arrays[color]


def summarize(arrays: dict, color: str) -> dict:
    """Rows, rows per status, the workspace volume of the converged tips and the mean /
    min / max of ``color`` over them."""
    ok = converged(arrays["status"])
    values = index_values(arrays, color)[ok]
    values = values[np.isfinite(values)]
    out = {"rows": len(arrays["status"]), "status": status_counts(arrays["status"]),
           "workspace_volume_m3": workspace_volume(arrays["tip"][ok]), "color": color}
    if len(values):
        out.update({f"mean_{color}": float(np.mean(values)), f"min_{color}": float(values.min()),
                    f"max_{color}": float(values.max())})
    return out
