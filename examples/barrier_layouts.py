"""Obstacle barriers on perturbed layouts: the paper's avoidance rows against the QP barrier.

Runs the first ``--cases`` cases of the obstacle scenario of ``ctrqp bench scenarios`` (tier
mild, seed 0: the start, the path, the cube's position and size perturbed; the same cases
as the benchmark's) with the QP on the paper's avoidance rows (``qp``) and with the obstacle
as a barrier (``qp-barrier``), prints the smallest clearance and the largest position error
of every run, and writes a figure: (A) the smallest clearance per case, (B) the largest
position error per case. With ``--case-plot`` it also writes the comparison figure of the
case where the paper's rows came closest to the cube.

    python examples/barrier_layouts.py [--cases 12] [--plot out/barrier.png] [--case-plot PATH]
"""

from __future__ import annotations

import argparse

import numpy as np

from ctrqp.bench.scenarios import draw
from ctrqp.plotting import plot_comparison, save_figure

CONTROLLERS = ("qp", "qp-barrier")


def run(cases: int) -> list[dict]:
    """Every case run with both controllers: ``{"case", "scenario", "results", "metrics"}``
    (results and their metrics by controller)."""
    out = []
    for k in range(cases):
        scn, _ = draw("obstacle", "mild", 0, k)
        results = {c: scn.run(c, raise_on_failure=False) for c in CONTROLLERS}
        out.append({"case": k, "scenario": scn, "results": results,
                    "metrics": {c: r.metrics() for c, r in results.items()}})
    return out


def figure(runs: list[dict]):
    """Clearance and position error per case, both controllers side by side."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    cases = np.array([r["case"] for r in runs])
    for j, c in enumerate(CONTROLLERS):
        m = [r["metrics"][c] for r in runs]
        x = cases + (j - 0.5) * 0.4
        axes[0].bar(x, [1e3 * v["min_obstacle_distance"] for v in m], width=0.4, label=c)
        axes[1].bar(x, [1e3 * v["max_position_error"] for v in m], width=0.4, label=c)
    axes[0].axhline(0.0, color="k", lw=0.8)
    axes[0].set_yscale("symlog", linthresh=0.05)  # tenths of mm next to tens of mm
    axes[0].set(title="(A) smallest clearance (below 0: inside)", xlabel="case",
                ylabel="mm (symlog)")
    axes[1].set(title="(B) largest position error", xlabel="case", ylabel="mm (log)",
                yscale="log")
    for ax in axes:
        ax.set_xticks(cases)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right upper")
    fig.suptitle("obstacle scenario, perturbed layouts (bench scenarios: mild, seed 0)")
    return fig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=12, help="cases to run (default 12)")
    ap.add_argument("--plot", default="out/barrier.png", help="the figure (default %(default)s)")
    ap.add_argument("--case-plot", default=None, metavar="PATH",
                    help="also the comparison figure of the closest case of the paper's rows")
    args = ap.parse_args()
    runs = run(args.cases)
    print(f"{'case':>4}" + "".join(f"{c + ' clearance':>24}{'max err':>10}" for c in CONTROLLERS))
    for r in runs:
        cells = [(1e3 * r["metrics"][c]["min_obstacle_distance"],
                  1e3 * r["metrics"][c]["max_position_error"]) for c in CONTROLLERS]
        print(f"{r['case']:>4}" + "".join(f"{d:>21.3f} mm{e:>7.3f} mm" for d, e in cells))
    print("wrote", save_figure(figure(runs), args.plot))
    if args.case_plot:
        worst = min(runs, key=lambda r: r["metrics"]["qp"]["min_obstacle_distance"])
        fig = plot_comparison(worst["results"], obstacles=worst["scenario"].obstacles,
                              title=f"obstacle, perturbed case {worst['case']}")
        print("wrote", save_figure(fig, args.case_plot))


if __name__ == "__main__":
    main()
