"""The figure of a map (matplotlib, Agg; a :class:`matplotlib.figure.Figure`, no global
backend change): (A) the workspace point cloud in 3D coloured by the map's index, (B) its top
view, (C) a slice through the cloud (the side view of the points within a slab around the
plane y = 0) and (D) the histogram of the index, with the rows per status in the title."""

from __future__ import annotations

import numpy as np

from ctrqp.batch.status import converged, status_counts
from ctrqp.batch.summary import index_values

__all__ = ["MAX_POINTS", "plot_map", "thin"]

MAX_POINTS = 20_000
"""Points drawn at most (a deterministic stride through the rows)."""

MM = 1e3


def thin(count: int, limit: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ``limit`` of ``count`` rows, evenly strided."""
    step = max(1, -(-count // limit))
    return np.arange(0, count, step)


def _label(color: str, unit: str) -> str:
    name = "tip height z" if color == "tip" else color
    return f"{name} ({unit})" if unit else name


def _norm(values: np.ndarray):
    """A logarithmic colour scale for positive values spanning more than 1.5 decades, else
    ``None`` (linear)."""
    from matplotlib.colors import LogNorm

    if len(values) and values.min() > 0 and values.max() > 30 * values.min():
        return LogNorm(values.min(), values.max())
    return None


def plot_map(arrays: dict, color: str, *, unit: str = "", title: str = ""):
    """The map figure of ``arrays`` (the columns of an evaluation, with ``tip`` and
    ``status``) coloured by ``color`` (a scalar quantity, or ``"tip"`` for the height)."""
    from matplotlib.figure import Figure

    ok = converged(arrays["status"])
    tips = arrays["tip"][ok] * MM
    values = index_values(arrays, color)[ok]
    finite = np.isfinite(values)
    tips, values = tips[finite], values[finite]
    pick = thin(len(tips))
    p, v = tips[pick], values[pick]
    fig = Figure(figsize=(13, 9.5), layout="constrained")
    label = _label(color, "mm" if color == "tip" else unit)
    norm = _norm(values)
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    art = ax3.scatter(p[:, 0], p[:, 1], p[:, 2], c=v, s=2, cmap="viridis", norm=norm,
                      depthshade=False)
    if len(p):
        ax3.set_box_aspect(np.maximum(np.ptp(p, axis=0), 1e-9))
    ax3.set(xlabel="x (mm)", ylabel="y (mm)", zlabel="z (mm)",
            title=f"(A) workspace, {len(tips)} tips ({len(p)} drawn)")
    fig.colorbar(art, ax=ax3, shrink=0.7, label=label)
    top = fig.add_subplot(2, 2, 2)
    order = np.argsort(v, kind="stable")
    top.scatter(p[order, 0], p[order, 1], c=v[order], s=2, cmap="viridis", norm=norm)
    top.set(xlabel="x (mm)", ylabel="y (mm)", title="(B) top view", aspect="equal")
    side = fig.add_subplot(2, 2, 3)
    slab = max(2.0, 0.05 * float(np.ptp(tips[:, 1]))) if len(tips) else 1.0
    near = np.abs(tips[:, 1]) <= slab
    s_pts, s_val = tips[near], values[near]
    s_pick = thin(len(s_pts))
    side.scatter(s_pts[s_pick, 0], s_pts[s_pick, 2], c=s_val[s_pick], s=3, cmap="viridis",
                 norm=norm)
    side.set(xlabel="x (mm)", ylabel="z (mm)", aspect="equal",
             title=f"(C) slice |y| <= {slab:.3g} mm ({int(near.sum())} tips)")
    hist = fig.add_subplot(2, 2, 4)
    if len(values):
        log = norm is not None
        bins = np.geomspace(values.min(), values.max(), 61).tolist() if log else 60
        hist.hist(values, bins=bins, color="tab:blue")
        if log:
            hist.set_xscale("log")
    hist.set(xlabel=label, ylabel="configurations", title=f"(D) histogram of {label}")
    counts = ", ".join(f"{k} {n}" for k, n in status_counts(arrays["status"]).items())
    fig.suptitle(f"{title}: {len(arrays['status'])} configurations ({counts})" if title
                 else counts)
    return fig
