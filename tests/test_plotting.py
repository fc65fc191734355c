"""The comparison figure: its panels, axis labels and units, legend entries, and the way
identical results are told apart -- read from the matplotlib objects."""

from __future__ import annotations

from pathlib import Path

import pytest

from ctrqp.plotting import plot_comparison, save_figure
from ctrqp.scenario import load_scenario

TASKS = Path(__file__).resolve().parents[1] / "tasks"


@pytest.fixture(scope="module")
def load_runs():
    scn = load_scenario(TASKS / "load.toml")
    return scn, scn.compare(["rr", "tsgp", "qp"])


@pytest.fixture(scope="module")
def obstacle_run():
    scn = load_scenario(TASKS / "obstacle.toml")
    return scn, {"tsgp": scn.run("tsgp")}


def _legend_labels(fig) -> list[str]:
    return [t.get_text() for leg in fig.legends for t in leg.get_texts()]


def _titled(fig, prefix: str):
    (ax,) = [ax for ax in fig.axes if ax.get_title().startswith(prefix)]
    return ax


def test_panels_labels_and_units(load_runs):
    scn, results = load_runs
    fig = plot_comparison(results, obstacles=scn.obstacles)
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles[:4] == ["(A) top view", "(B) side view",
                          "(C) oriented compliance $\\mu^d_c$", "(D) position error"]
    assert titles[4] == "(E) elastic stability"
    assert titles[5:] == [f"{c}: joint velocities" for c in ("rr", "tsgp", "qp")]
    for prefix in ("(A)", "(B)"):
        ax = _titled(fig, prefix)
        assert ax.get_aspect() == 1.0 and ax.get_xlabel() == "x (mm)"
        assert ax.get_ylabel() in ("y (mm)", "z (mm)")
    assert _titled(fig, "(C)").get_ylabel() == "m/N"
    err = _titled(fig, "(D)")
    assert err.get_yscale() == "log" and "mm" in err.get_ylabel()
    for ax in fig.axes:  # every axis with data says what it is, time series in seconds
        if ax.lines:
            assert ax.get_ylabel(), ax.get_title()
        if ax.get_title().startswith(("(C)", "(D)")) or "joint velocities" in ax.get_title():
            assert ax.get_xlabel() == "time (s)"


def test_one_shared_legend_outside_the_data_with_identical_runs_told_apart(load_runs):
    scn, results = load_runs
    fig = plot_comparison(results, obstacles=scn.obstacles)
    assert all(ax.get_legend() is None for ax in fig.axes)  # no legend over the data
    labels = _legend_labels(fig)
    assert labels[:4] == ["rr", "tsgp", "qp (= tsgp)", "desired"]
    assert {r"$\dot\alpha_1$ (rad/s)", r"$\dot\beta_3$ (mm/s)"} <= set(labels)
    top = _titled(fig, "(A)")
    styles = {ln.get_label(): ln for ln in top.lines}
    assert styles["qp (= tsgp)"].get_linestyle() == "--"
    assert styles["desired"].get_zorder() > styles["tsgp"].get_zorder()  # drawn on top


def test_a_single_run_has_no_empty_panels(load_runs, tmp_path):
    scn, results = load_runs
    fig = plot_comparison({"tsgp": results["tsgp"]}, obstacles=scn.obstacles)
    data_axes = [ax for ax in fig.axes if ax.get_title()]
    assert len(data_axes) == 6 and all(ax.lines for ax in data_axes)
    path = save_figure(fig, tmp_path / "one.png")
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_obstacle_figure_has_clearance_in_its_own_panel(obstacle_run):
    scn, results = obstacle_run
    fig = plot_comparison(results, obstacles=scn.obstacles)
    clearance = _titled(fig, "(E)")
    assert clearance.get_title() == "(E) clearance" and clearance.get_ylabel() == "mm"
    assert any(list(ln.get_ydata()) == [0.0, 0.0] for ln in clearance.lines)  # zero line
    assert _titled(fig, "(D)").get_yscale() == "log"  # the zero line is not in the errors
    assert _titled(fig, "(F)").get_title() == "(F) elastic stability"
    labels = _legend_labels(fig)
    assert {"obstacle", "closest point", "tsgp", "desired"} <= set(labels)


def test_nothing_to_plot_is_an_error():
    with pytest.raises(ValueError, match="nothing to plot"):
        plot_comparison({})
