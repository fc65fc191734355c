"""``ctrqp map`` and map specs: arrays, figure and recording read back; one-line errors
before any work."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ctrqp.batch as cb
from ctrqp.batch.spec import load_map, parse_map
from ctrqp.cli import main
from ctrqp.errors import ScenarioError
from ctrqp.logging import read_rrd

ROOT = Path(__file__).resolve().parents[1]

GRID = """
name = "line"
[robot]
preset = "paper"
[grid]
alpha_1 = [-3.0, 3.0, 20]
gamma_1 = 0.06
alpha_2 = 2.0
gamma_2 = [0.05, 0.3, 2]
alpha_3 = -1.0
gamma_3 = 0.04
[output]
quantities = ["tip", "vmi"]
color = "vmi"
"""


def test_shipped_workspace_spec_parses():
    spec = load_map(ROOT / "tasks" / "workspace.toml")
    assert spec.robot.name == "paper" and spec.color == "vmi"
    assert isinstance(spec.rows, cb.Samples) and spec.rows.count >= 10_000
    assert spec.quantities[0] == "tip" and "vmi" in spec.quantities


def test_map_writes_arrays_figure_and_recording(tmp_path, capsys):
    spec = tmp_path / "line.toml"
    spec.write_text(GRID)
    out, png, rrd = tmp_path / "o" / "line.parquet", tmp_path / "line.png", tmp_path / "l.rrd"
    assert main(["map", str(spec), "--out", str(out), "--plot", str(png), "--rrd", str(rrd),
                 "--workers", "1"]) == 0
    text = capsys.readouterr().out
    assert "40 configurations" in text and "status: ok 20, outside 20" in text
    arrays, meta = cb.read_output(out)
    assert meta["complete"] and arrays["q"].shape == (40, 6)
    assert np.sum(arrays["status"] == cb.status.OUTSIDE) == 20  # gamma_2 = 0.3 m: kept, marked
    assert np.all(np.isnan(arrays["vmi"][arrays["status"] == cb.status.OUTSIDE]))
    assert png.stat().st_size > 10_000
    data = read_rrd(rrd)
    tips = np.asarray(data["/map/tips"]["static"]["Points3D:positions"])
    assert tips.shape == (20, 3)
    ok = arrays["status"] == cb.status.OK
    assert np.allclose(np.sort(tips[:, 2]), np.sort(arrays["tip"][ok, 2]), atol=1e-6)
    assert "/summary" in data


@pytest.mark.parametrize("argv, words", [
    (["--out", "x.csv"], "unknown format"),
    (["--plot", "x.abc"], "unknown format"),
    (["--rrd", "x.png"], "unknown format"),
    (["--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask scheduler"),
])
def test_map_usage_errors_are_one_line(tmp_path, capsys, argv, words):
    spec = tmp_path / "line.toml"
    spec.write_text(GRID)
    assert main(["map", str(spec), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ctrqp: error:") and words in err[0]


@pytest.mark.parametrize("edit, words", [
    (lambda t: t.replace("[grid]", "[grid]\nalpha_4 = 1.0"), "did you mean"),
    (lambda t: t.replace("color = \"vmi\"", "color = \"J\""), "scalar quantities"),
    (lambda t: t.replace("\"vmi\"]", "\"vmj\"]"), "unknown quantity"),
    (lambda t: t + "\n[samples]\ncount = 3\n", "either a [samples] or a [grid]"),
    (lambda t: t.replace("gamma_1 = 0.06", ""), "gamma_1: missing"),
    (lambda t: t.replace("[-3.0, 3.0, 20]", "[-3.0, 3.0, 2.5]"), "whole count"),
])
def test_bad_specs_name_the_key(tmp_path, capsys, edit, words):
    spec = tmp_path / "bad.toml"
    spec.write_text(edit(GRID))
    assert main(["map", str(spec)]) == 2
    err = capsys.readouterr().err
    assert str(spec) in err and words in err


def test_spec_robot_table_is_the_task_files(tmp_path):
    import tomllib

    data = tomllib.loads(GRID)
    data["robot"] = {"preset": "two_tube", "max_step": 0.002}
    data["grid"] = {"gamma_1": 0.05, "gamma_2": 0.05}
    spec = parse_map(data)
    assert spec.robot.n == 2 and spec.robot.max_step == 0.002
    with pytest.raises(ScenarioError, match="robot"):
        parse_map({**data, "robot": {"preset": "paper", "tube": []}})


def test_map_figure_panels(robot):
    from ctrqp.batch.figure import plot_map

    out = cb.evaluate(robot, cb.Samples(robot, 20, seed=1), quantities=("tip", "vmi"),
                      engine="serial", progress=False)
    fig = plot_map(out, "vmi", unit="m^3", title="t")
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert [t[:3] for t in titles] == ["(A)", "(B)", "(C)", "(D)"]
    assert "20 configurations (ok 20)" in fig.get_suptitle()
