"""Figures of closed-loop runs in the style of the paper's Fig. 3-5 (matplotlib, Agg).

:func:`plot_comparison` draws, for one or several controllers of one scenario:

* (A) top view (x-y) and (B) side view (x-z) of the tip paths and the desired trajectory;
  with obstacles also the obstacle clouds, the paths of the backbone point closest to them
  (dotted) and, in (B), backbones along the run,
* (C) the scenario's index and (D) the position error along the trajectory (and, with
  obstacles, the backbone-obstacle distance),
* (E) the joint velocities of each controller (rotations in rad/s on the left axis,
  translations in mm/s on the right).

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas, so no display and
no global backend change are needed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ctrqp.simulation import named_results

__all__ = ["INDEX_LABELS", "plot_comparison", "save_figure"]

INDEX_LABELS = {
    "vmi": r"tip VMI $\mu_v$",
    "vmi_weighted": r"weighted tip VMI $\mu_v(J_w)$",
    "oriented_vmi": r"oriented body VMI $\mu^d_{v}$ (closest point)",
    "oriented_cmi": r"oriented compliance $\mu^d_c$ (m/N)",
}

_COLORS = {"rr": "tab:red", "dls": "tab:blue", "tsgp": "tab:green", "qp": "tab:purple"}


def _color(name: str, i: int) -> str:
    key = name.split(":")[0].lower()
    if key in _COLORS and i < 10:
        return _COLORS[key]
    return f"C{i % 10}"


def _cloud(obstacles) -> np.ndarray | None:
    if obstacles is None:
        return None
    if isinstance(obstacles, np.ndarray):
        return obstacles.reshape(-1, 3)
    pts = [np.asarray(getattr(o, "points", o), dtype=float).reshape(-1, 3) for o in obstacles]
    return np.vstack(pts) if pts else None


def plot_comparison(results, *, obstacles=None, title: str | None = None,
                    controllers: Sequence[str] | None = None):
    """A :class:`matplotlib.figure.Figure` comparing ``results`` (a ``{name: result}`` map,
    a list of results or a single :class:`~ctrqp.simulation.SimulationResult`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    items = named_results(results)
    if controllers is not None:
        items = [(k, v) for k, v in items if k in controllers]
    if not items:
        raise ValueError("nothing to plot: no results")
    first = items[0][1]
    has_obs = any(r.has_obstacles for _, r in items)
    ncols = max(4, len(items))
    fig = Figure(figsize=(4.0 * ncols, 7.6), layout="constrained")
    FigureCanvasAgg(fig)
    gs = fig.add_gridspec(2, ncols)
    ax_top = fig.add_subplot(gs[0, 0])
    ax_side = fig.add_subplot(gs[0, 1])
    ax_idx = fig.add_subplot(gs[0, 2])
    ax_err = fig.add_subplot(gs[0, 3])
    cloud = _cloud(obstacles)
    mm = 1e3

    # (A), (B): tip paths
    for ax, (i, j), label in ((ax_top, (0, 1), "top view"), (ax_side, (0, 2), "side view")):
        if cloud is not None and len(cloud):
            ax.scatter(cloud[:, i] * mm, cloud[:, j] * mm, s=1, c="0.6", label="obstacle")
        tgt = first.target
        if tgt is not None and len(tgt):
            ax.plot(tgt[:, i] * mm, tgt[:, j] * mm, "k--", lw=1.0, label="desired")
        for n, (name, r) in enumerate(items):
            if not r.steps:
                continue
            path = np.vstack([r.tip0, r.tip])
            ax.plot(path[:, i] * mm, path[:, j] * mm, color=_color(name, n), lw=1.3,
                    label=name)
            if r.has_obstacles and np.any(np.isfinite(r.closest_point)):
                cp = r.closest_point
                ax.plot(cp[:, i] * mm, cp[:, j] * mm, color=_color(name, n), lw=0.9,
                        ls=":")
            if has_obs and r.backbones and ax is ax_side:
                for bb in [*r.backbones[::max(1, r.steps // 6)], r.backbones[-1]]:
                    ax.plot(bb[:, i] * mm, bb[:, j] * mm, color=_color(name, n), lw=0.5,
                            alpha=0.35)
        if not has_obs:  # zoom on the tip paths
            pts = np.vstack([np.vstack([r.tip0, r.tip]) for _, r in items if r.steps]
                            + ([first.target] if first.target is not None
                               and len(first.target) else []))
            lo, hi = pts.min(axis=0) * mm, pts.max(axis=0) * mm
            pad = np.maximum(0.08 * (hi - lo), 1.0)
            ax.set_xlim(lo[i] - pad[i], hi[i] + pad[i])
            ax.set_ylim(lo[j] - pad[j], hi[j] + pad[j])
        ax.set_xlabel("x (mm)")
        ax.set_ylabel(("y" if j == 1 else "z") + " (mm)")
        ax.set_title(f"({'A' if ax is ax_top else 'B'}) {label}")
        ax.set_aspect("equal", adjustable="datalim" if has_obs else "box")
        ax.grid(alpha=0.3)
    ax_top.legend(fontsize=7, loc="best")

    # (C) index, (D) error (+ distance)
    for n, (name, r) in enumerate(items):
        if not r.steps:
            continue
        steps = np.arange(r.steps)
        ax_idx.plot(steps, r.index, color=_color(name, n), lw=1.2, label=name)
        ax_err.plot(steps, r.position_error * mm, color=_color(name, n), lw=1.2, label=name)
    ax_idx.set_title("(C) " + INDEX_LABELS.get(first.index_name, first.index_name))
    ax_idx.set_xlabel("step")
    ax_err.set_title("(D) position error")
    ax_err.set_xlabel("step")
    ax_err.set_ylabel("mm")
    for c in first.corners:
        ax_err.axvline(c, color="0.8", lw=0.8, zorder=0)
        ax_idx.axvline(c, color="0.8", lw=0.8, zorder=0)
    if has_obs:
        ax_d = ax_err.twinx()
        for n, (name, r) in enumerate(items):
            if r.steps and r.has_obstacles:
                ax_d.plot(np.arange(r.steps), r.obstacle_distance * mm, color=_color(name, n),
                          ls=":", lw=1.2)
        ax_d.axhline(0.0, color="k", lw=0.6)
        ax_d.set_ylabel("obstacle distance (mm, dotted)")
    for ax in (ax_idx, ax_err):
        ax.grid(alpha=0.3)
    ax_idx.legend(fontsize=7, loc="best")

    # (E) joint velocities
    nq = len(first.q0)
    names = [f"{'α' if k % 2 == 0 else 'β'}{k // 2 + 1}" for k in range(nq)]
    for n, (name, r) in enumerate(items[:ncols]):
        ax = fig.add_subplot(gs[1, n])
        ax_b = ax.twinx()
        if r.steps:
            steps = np.arange(r.steps)
            for k in range(nq):
                if k % 2 == 0:
                    ax.plot(steps, r.qdot[:, k], lw=1.0, color=f"C{k // 2}", label=names[k])
                else:
                    ax_b.plot(steps, r.qdot[:, k] * mm, lw=1.0, ls="--", color=f"C{k // 2}",
                              label=names[k])
        for c in first.corners:
            ax.axvline(c, color="0.8", lw=0.8, zorder=0)
        status = "" if r.completed else f" (stopped at step {r.steps})"
        ax.set_title(f"(E) {name} joint velocities{status}", fontsize=9)
        ax.set_xlabel("step")
        ax.set_ylabel("α-dot (rad/s, solid)")
        ax_b.set_ylabel("β-dot (mm/s, dashed)")
        ax.grid(alpha=0.3)
        if n == 0:
            h1, l1 = ax.get_legend_handles_labels()
            h2, l2 = ax_b.get_legend_handles_labels()
            ax.legend(h1 + h2, l1 + l2, fontsize=7, ncol=2, loc="best")
    fig.suptitle(title or f"{first.scenario}: {', '.join(k for k, _ in items)}")
    return fig


def save_figure(fig, path: str | Path, *, dpi: int = 120) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix: png, pdf, svg, ...)."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
