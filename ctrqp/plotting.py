"""Figures of closed-loop runs in the style of the paper's Fig. 3-5 (matplotlib, Agg).

:func:`plot_comparison` draws, for one or several controllers of one scenario:

* (A) top view (x-y) and (B) side view (x-z) of the tip paths with the desired trajectory on
  top (equal aspect); with obstacles also the obstacle clouds, the paths of the backbone
  point closest to them (dotted, "closest point") and, in (B), backbones along the run;
* (C) the scenario's index (label and unit from :mod:`ctrqp.indices`), (D) the position
  error on a log scale, with obstacles (E) the clearance to the obstacles, and last the
  elastic stability measure with the snap events marked (unless it is the scenario's index);
* one panel per controller of its joint velocities (rotations in rad/s, solid, left axis;
  translations in mm/s, dashed, right axis).

The x axis of every time series is the time of the recorded state, ``(k + 1) dt`` (s);
the trajectory's corners are grey vertical lines. Controllers whose results are identical to
an earlier one's (e.g. the QP and TSGP when no inequality is active) are drawn dashed and
labelled ``"qp (= tsgp)"``. Two shared legends sit outside the data, on the right:
controllers above, joint velocities below them. Figures are built on
:class:`matplotlib.figure.Figure` with the Agg canvas: no display, no global backend change.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ctrqp.indices import INDICES
from ctrqp.results import SimulationResult, named_results

__all__ = ["plot_comparison", "save_figure"]

MM = 1e3
_COLORS = {"rr": "tab:red", "dls": "tab:blue", "tsgp": "tab:green", "qp": "tab:purple"}


def _color(name: str, i: int) -> str:
    key = name.split(":")[0].lower()
    return _COLORS.get(key, f"C{(i + 4) % 10}")


def _cloud(obstacles) -> np.ndarray | None:
    if obstacles is None:
        return None
    if isinstance(obstacles, np.ndarray):
        return obstacles.reshape(-1, 3)
    pts = [np.asarray(getattr(o, "points", o), dtype=float).reshape(-1, 3) for o in obstacles]
    return np.vstack(pts) if pts else None


def _styles(items: list[tuple[str, SimulationResult]]) -> list[tuple[str, str, str]]:
    """``(label, colour, line style)`` per controller; duplicates of an earlier result dashed."""
    out = []
    for n, (name, r) in enumerate(items):
        twin = next((other for other, o in items[:n] if o.steps == r.steps and r.steps
                     and np.allclose(o.tip, r.tip, rtol=0, atol=1e-9)), None)
        label = name if twin is None else f"{name} (= {twin})"
        out.append((label, _color(name, n), "-" if twin is None else "--"))
    return out


def _times(r: SimulationResult) -> np.ndarray:
    return (np.arange(r.steps) + 1.0) * r.dt


def _corners(ax, first: SimulationResult) -> None:
    for c in first.corners:
        ax.axvline((c + 1) * first.dt, color="0.85", lw=0.8, zorder=0)


def _spatial(ax, items, styles, cloud, axes: tuple[int, int], title: str) -> None:
    i, j = axes
    first = items[0][1]
    has_obs = cloud is not None and len(cloud) > 0
    if has_obs:
        ax.scatter(cloud[:, i] * MM, cloud[:, j] * MM, s=1, c="0.65", label="obstacle")
    for (_, r), (label, color, ls) in zip(items, styles, strict=True):
        if not r.steps:
            continue
        path = np.vstack([r.tip0, r.tip])
        ax.plot(path[:, i] * MM, path[:, j] * MM, color=color, ls=ls, lw=1.4, label=label)
        if r.has_obstacles and np.any(np.isfinite(r.closest_point)):
            cp = r.closest_point
            ax.plot(cp[:, i] * MM, cp[:, j] * MM, color=color, lw=0.9, ls=":",
                    label="closest point" if j == 1 else None)
        if has_obs and r.backbones and j == 2:
            for bb in [*r.backbones[::max(1, r.steps // 6)], r.backbones[-1]]:
                ax.plot(bb[:, i] * MM, bb[:, j] * MM, color=color, lw=0.5, alpha=0.35)
    if first.steps:
        tgt = first.target
        ax.plot(tgt[:, i] * MM, tgt[:, j] * MM, color="k", ls=(0, (2, 2)), lw=0.9, zorder=5,
                label="desired")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel(("y" if j == 1 else "z") + " (mm)")
    ax.set_title(title)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)


def _series(ax, items, styles, values, title: str, ylabel: str, *, log: bool = False) -> None:
    for (_, r), (label, color, ls) in zip(items, styles, strict=True):
        if r.steps:
            ax.plot(_times(r), values(r), color=color, ls=ls, lw=1.2, label=label)
    _corners(ax, items[0][1])
    if log:
        ax.set_yscale("log")
    ax.set_title(title)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="both" if log else "major")


def _stability(ax, items, styles, letter: str) -> None:
    """The elastic stability measure per step, snap events marked with crosses."""
    _series(ax, items, styles, lambda r: r.indices["stability"],
            f"({letter}) elastic stability", "measure (1 = straight, untwisted)")
    for (_, r), (_, color, _) in zip(items, styles, strict=True):
        k = np.flatnonzero(r.snap) if r.steps else np.zeros(0, dtype=int)
        if len(k):
            ax.plot(_times(r)[k], r.indices["stability"][k], "x", color=color, ms=7,
                    label="snap event")
    ax.axhline(0.0, color="k", lw=0.7)


def _joint_velocities(ax, name: str, r: SimulationResult, first: SimulationResult):
    """Draw one controller's joint velocities; returns the translation (right) axis."""
    ax_b = ax.twinx()
    nq = len(first.q0)
    if r.steps:
        t = _times(r)
        for k in range(nq):
            tube = k // 2 + 1
            if k % 2 == 0:
                ax.plot(t, r.qdot[:, k], lw=1.0, color=f"C{tube - 1}",
                        label=rf"$\dot\alpha_{tube}$ (rad/s)")
            else:
                ax_b.plot(t, r.qdot[:, k] * MM, lw=1.0, ls="--", color=f"C{tube - 1}",
                          label=rf"$\dot\beta_{tube}$ (mm/s)")
    _corners(ax, first)
    status = "" if r.completed else f" (stopped at step {r.steps})"
    ax.set_title(f"{name}: joint velocities{status}", fontsize=9)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(r"$\dot\alpha$ (rad/s, solid)")
    ax_b.set_ylabel(r"$\dot\beta$ (mm/s, dashed)")
    ax.grid(alpha=0.3)
    return ax_b


def _legend(fig, axes, loc: str, ncol: int) -> None:
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab and not lab.startswith("_") and lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, loc=loc, ncol=min(ncol, len(labels)), fontsize=8,
                   frameon=False)


def plot_comparison(results, *, obstacles=None, title: str | None = None,
                    controllers: Sequence[str] | None = None):
    """A :class:`matplotlib.figure.Figure` comparing ``results`` (a ``{name: result}`` map,
    a list of results or a single :class:`~ctrqp.results.SimulationResult`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    items = named_results(results)
    if controllers is not None:
        items = [(k, v) for k, v in items if k in controllers]
    if not items:
        raise ValueError("nothing to plot: no results")
    first = items[0][1]
    styles = _styles(items)
    cloud = _cloud(obstacles)
    has_obs = any(r.has_obstacles for _, r in items)
    show_stability = first.index_name != "stability"
    ntop = 4 + has_obs + show_stability
    fig = Figure(figsize=(3.6 * ntop, 8.4), layout="constrained")
    FigureCanvasAgg(fig)
    rows = fig.add_gridspec(2, 1, height_ratios=[1.15, 1.0])
    top_grid = rows[0].subgridspec(1, ntop)
    bottom_grid = rows[1].subgridspec(1, len(items))
    top = [fig.add_subplot(top_grid[0, k]) for k in range(ntop)]
    bottom = [fig.add_subplot(bottom_grid[0, k]) for k in range(len(items))]
    _spatial(top[0], items, styles, cloud, (0, 1), "(A) top view")
    _spatial(top[1], items, styles, cloud, (0, 2), "(B) side view")
    index = INDICES.get(first.index_name)
    label = index.label if index else first.index_name
    unit = index.unit if index else ""
    _series(top[2], items, styles, lambda r: r.index, f"(C) {label}", unit or "(-)")
    _series(top[3], items, styles, lambda r: np.maximum(r.position_error, 1e-9) * MM,
            "(D) position error", "mm (log)", log=True)
    if has_obs:
        _series(top[4], items, styles, lambda r: r.obstacle_distance * MM, "(E) clearance",
                "mm")
        top[4].axhline(0.0, color="k", lw=0.7)
    if show_stability:
        _stability(top[-1], items, styles, "EF"[has_obs])
    right = [_joint_velocities(ax, name, r, first)
             for ax, (name, r) in zip(bottom, items, strict=True)]
    _legend(fig, [top[0], top[1], top[-1]], "outside right upper", 1)
    _legend(fig, [bottom[0], right[0]], "outside right lower", 1)
    fig.suptitle(title or f"{first.scenario}: {', '.join(k for k, _ in items)}")
    return fig


def save_figure(fig, path: str | Path, *, dpi: int = 120) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix: png, pdf, svg, ...)."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
