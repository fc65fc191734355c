"""Figures of merit of a map: the workspace volume of its tip cloud and the statistics of an
index over the rows that have an equilibrium."""

from __future__ import annotations

import numpy as np

from ctrqp.batch.status import converged, status_counts

__all__ = ["VOXEL", "index_values", "summarize", "workspace_volume"]

VOXEL = 2e-3
"""Edge of the voxels that measure a workspace volume (m)."""


def workspace_volume(tips: np.ndarray, voxel: float = VOXEL) -> float:
    """Volume (m^3) of the voxels of edge ``voxel`` that hold at least one tip of ``tips``
    (N x 3; rows with NaN ignored): the reachable workspace sampled by the map, at that
    resolution."""
    pts = np.asarray(tips, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        return 0.0
    cells = np.unique(np.floor(pts / voxel).astype(np.int64), axis=0)
    return float(len(cells) * voxel**3)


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
