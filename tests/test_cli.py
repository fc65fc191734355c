"""The ``ctrqp`` command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ctrqp.cli import main

ROOT = Path(__file__).resolve().parents[1]
TASKS = ROOT / "tasks"
REQUIRED = {"steps": int, "completed": bool, "mean_position_error": float,
            "max_position_error": float, "final_position_error": float, "min_index": float,
            "mean_index": float, "peak_joint_speed": float}


def test_info(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "paper robot" in out
    for text in ("0.640", "0.953", "1.400", "500", "250", "100", "20.0", "10..200"):
        assert text in out, text
    assert "solved shape" in out and "tip" in out and "residual" in out


def test_info_quiet_keeps_the_solved_shape(capsys):
    assert main(["info", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("solved shape") and "tube" not in out.splitlines()[0]
    assert "warm solve from a neighbour one control step away" in out


def test_info_with_a_load(capsys):
    assert main(["info", "--gamma", "0.05", "0.05", "0.05", "--force", "0", "0", "-0.1"]) == 0
    assert "tip force = [0.0, 0.0, -0.1] N" in capsys.readouterr().out


def test_compare_writes_json_figure_and_recording(tmp_path, capsys):
    out_json, out_png, out_rrd = tmp_path / "m.json", tmp_path / "f.png", tmp_path / "r.rrd"
    rc = main(["compare", str(TASKS / "load.toml"), "--json", str(out_json), "--plot",
               str(out_png), "--rrd", str(out_rrd), "--quiet"])
    assert rc == 0
    captured = capsys.readouterr()
    assert captured.out == ""  # --quiet: no table, no progress
    data = json.loads(out_json.read_text())
    assert list(data) == ["rr", "dls", "tsgp", "qp"]
    for name, m in data.items():
        for key, kind in REQUIRED.items():
            assert isinstance(m[key], kind), (name, key, m[key])
        assert m["completed"] is True and m["steps"] == 20
        assert "min_obstacle_distance" in m and m["min_obstacle_distance"] is None
    assert data["tsgp"]["final_position_error"] < data["rr"]["final_position_error"]
    assert out_png.stat().st_size > 10_000 and out_png.read_bytes()[:4] == b"\x89PNG"
    from ctrqp.logging import read_rrd

    rec = read_rrd(out_rrd)
    for name in ("rr", "dls", "tsgp", "qp"):
        assert len(rec[f"/{name}/metrics/position_error"]["step"]) == 20
        vals = [v[0] for v in rec[f"/{name}/metrics/position_error"]["Scalars:scalars"]]
        assert vals[-1] == pytest.approx(data[name]["final_position_error"], rel=1e-12)


def test_compare_runs_a_bench_scenarios_case(tmp_path):
    """``--case`` reruns a case of ``ctrqp bench scenarios`` with the same numbers."""
    from ctrqp.bench.scenarios import bench_scenarios

    record = bench_scenarios(samples=1, workers=1, quiet=True, scenarios=("load",))
    out = tmp_path / "case.json"
    assert main(["compare", "--case", "load:mild:0:0", "--controllers", "rr,tsgp", "--json",
                 str(out), "--quiet"]) == 0
    data = json.loads(out.read_text())
    for name in ("rr", "tsgp"):
        bench = record["records"][0]["controllers"][name]
        assert data[name]["max_position_error"] == bench["max_error"]
        assert data[name]["mean_index"] == bench["mean_index"]
        assert data[name]["peak_rotation_speed"] == bench["peak_rotation_speed"]


def test_compare_prints_a_table(capsys):
    assert main(["compare", str(TASKS / "load.toml"), "--controllers", "rr,tsgp",
                 "--progress"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert lines[0].startswith("load (")
    header = lines[1]
    for col in ("controller", "steps", "mean err", "max err", "final err", "min index",
                "mean index", "min dist", "peak"):
        assert col in header
    rows = [line.split()[0] for line in lines[4:]]
    assert rows == ["rr", "tsgp"]
    assert "20/20" in lines[4]
    assert "load/rr" in captured.err  # progress bars go to stderr


def test_no_progress_bars_when_stderr_is_not_a_terminal(capsys):
    assert main(["run", str(TASKS / "load.toml"), "--controller", "rr"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and "20/20" in captured.out  # the plain summary


def test_run_one_controller(tmp_path, capsys):
    path = tmp_path / "run.json"
    rc = main(["run", str(TASKS / "load.toml"), "--controller", "rr", "--json", str(path),
               "--quiet"])
    assert rc == 0 and capsys.readouterr().out == ""
    data = json.loads(path.read_text())
    assert data["controller"] == "rr" and data["metrics"]["completed"] is True
    assert len(data["q"]) == 20 and len(data["q"][0]) == 6
    assert data["metrics"]["final_position_error"] == pytest.approx(
        np.linalg.norm(np.subtract(data["tip"][-1], data["target"][-1])))


def test_run_defaults_to_tsgp_and_accepts_a_qp_backend(capsys):
    assert main(["run", str(TASKS / "load.toml")]) == 0
    out = capsys.readouterr().out
    assert "\ntsgp " in out
    import qpsolvers

    backend = "clarabel" if "clarabel" in qpsolvers.available_solvers else \
        qpsolvers.available_solvers[0]
    assert main(["run", str(TASKS / "load.toml"), "--controller", f"qp:{backend}"]) == 0
    assert f"qp:{backend}" in capsys.readouterr().out


def test_malformed_task_file_exits_2_with_file_and_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text((TASKS / "load.toml").read_text().replace("points = 20", "points = -3"))
    assert main(["compare", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "trajectory.points" in err and ">= 1" in err
    bad.write_text((TASKS / "load.toml").read_text() + "\n[extra]\nx = 1\n")
    assert main(["run", str(bad)]) == 2
    assert "extra" in capsys.readouterr().err
    assert main(["run", str(tmp_path / "nope.toml")]) == 2
    assert "nope.toml" in capsys.readouterr().err


def test_unknown_controller_is_a_usage_error(capsys):
    assert main(["run", str(TASKS / "load.toml"), "--controller", "lqr"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ctrqp: error: --controller:") and "lqr" in err


def test_a_failed_run_exits_1_and_still_writes(tmp_path, capsys):
    text = (TASKS / "load.toml").read_text() + "\n[[controllers]]\ntype = \"dls\"\n" \
        "name = \"undamped\"\ndamping = 0.0\njoint_weight = 0.0\n"
    bad = tmp_path / "undamped.toml"
    bad.write_text(text)
    path = tmp_path / "undamped.json"
    rc = main(["run", str(bad), "--controller", "undamped", "--json", str(path), "--quiet"])
    assert rc == 1
    err = capsys.readouterr().err
    assert "undamped: step 0 of 20" in err and "damping" in err
    data = json.loads(path.read_text())
    assert data["metrics"]["completed"] is False and data["metrics"]["steps"] == 0


def test_an_unreachable_trajectory_is_refused_before_the_run(tmp_path, capsys):
    text = (TASKS / "load.toml").read_text().replace(
        "end = [0.0106066, 0.0, 0.0106066]", "end = [0.0, 0.0, 0.5]")
    far = tmp_path / "far.toml"
    far.write_text(text)
    assert main(["run", str(far), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "far.toml: trajectory: point" in err and "out of reach" in err


def test_bench_step(tmp_path, capsys):
    path = tmp_path / "step.json"
    assert main(["bench", "step", "--samples", "2", "--seed", "1", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    assert "tsgp" in out and "step ms" in out
    data = json.loads(path.read_text())
    assert data["samples"] == 2 and data["seed"] == 1 and "tsgp" in data["solvers"]


@pytest.mark.parametrize("what", ["fk", "hessian"])
def test_bench_fk_and_hessian_are_wired_to_ctrqp_bench(what, monkeypatch, tmp_path):
    import ctrqp.bench

    calls = []
    monkeypatch.setattr(ctrqp.bench, what, lambda **kw: calls.append(kw) or {})
    path = str(tmp_path / "b.json")
    assert main(["bench", what, "--samples", "3", "--seed", "4", "--json", path,
                 "--quiet"]) == 0
    assert calls == [{"samples": 3, "seed": 4, "json_path": path, "quiet": True}]
    calls.clear()
    assert main(["bench", what]) == 0
    assert calls == [{"json_path": None, "quiet": False}]  # the benchmark's own defaults


def test_bench_rejects_bad_sample_counts(capsys):
    with pytest.raises(SystemExit):
        main(["bench", "step", "--samples", "0"])
    assert "positive integer" in capsys.readouterr().err


@pytest.mark.parametrize("module", ["ctrqp", "ctrqp.cli"])
def test_console_entry_point(module):
    out = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True,
                         text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0
    for cmd in ("info", "run", "compare", "bench"):
        assert cmd in out.stdout


def test_version(capsys):
    from ctrqp.version import __version__

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"ctrqp {__version__}"


def _one_line_usage_error(argv, capsys, *texts):
    """``argv`` fails with exit status 2, one line on stderr containing ``texts``, and no
    work done (nothing on stdout)."""
    try:
        rc = main(argv)
    except SystemExit as exc:  # parse errors leave through argparse
        rc = exc.code
    captured = capsys.readouterr()
    assert rc == 2, captured
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("ctrqp: error: "), captured.err
    for text in texts:
        assert text in lines[0], (text, lines[0])


def test_user_errors_are_one_line_before_any_work(tmp_path, capsys):
    square = str(TASKS / "square.toml")
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    cases = [
        (["run", square, "--plot", str(tmp_path / "x.xyz")], "--plot", "'.xyz'", ".png"),
        (["run", square, "--rrd", str(tmp_path / "x.rec")], "--rrd", ".rrd"),
        (["run", square, "--rrd", str(a_file / "x.rrd")], "not a folder"),
        (["compare", square, "--json", str(tmp_path)], "--json", "is a folder"),
        (["compare", square, "--controllers", "tsgp,foo"], "--controllers", "'foo'", "tsgp"),
        (["run", square, "--controller", "qp:foo"], "--controller", "'foo'", "installed"),
        (["bench", "fk", "--subset", "3"], "--subset"),
        (["bench", "step", "--samples", "0"], "positive integer"),
        (["bench", "map", "--parts", "tip,warmm"], "unknown cases", "'warmm'", "warm, rows"),
        (["bench", "fk", "--samples", "2", "--baseline", "nosuchmod"], "'nosuchmod'",
         "PYTHONPATH"),
        (["bench", "accuracy", "--samples", "2", "--baseline", "nosuchmod"], "'nosuchmod'"),
        (["bench"], "BENCHMARK"),
        (["frob"], "'frob'", "info"),
        (["info", "--gamma", "0.5", "0.05", "0.05"], "gamma_1", "0.5"),
        (["info", "--gamma", "0.05", "0.05"], "--gamma", "3 values"),
        (["run", str(TASKS / "workspace.toml")], "map spec", "ctrqp map"),
        (["map", square], "task file", "ctrqp run"),
        (["compare"], "task file or --case"),
        (["compare", square, "--case", "square:mild:0:0"], "one of them"),
        (["run", "--case", "obstacle:mild:1"], "SCENARIO:TIER:SEED:N", "square, obstacle"),
        (["compare", "--case", "load:wild:0:0"], "TIER one of mild, broad"),
        (["compare", "--case", "load:mild:x:0"], "SEED and N must be integers"),
    ]
    for argv, *texts in cases:
        _one_line_usage_error([*argv, "--quiet"] if argv[0] != "frob" else argv, capsys,
                              *texts)


def test_every_flag_has_help():
    import argparse

    from ctrqp.cli import build_parser

    def parsers(p):
        yield p
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    yield from parsers(sub)

    for p in parsers(build_parser()):
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                continue
            assert action.help, (p.prog, action.dest)
    for p in parsers(build_parser()):
        dests = {a.dest for a in p._actions}
        if p.prog.count(" ") and not dests & {"command", "what"}:
            assert {"quiet", "progress"} <= dests, p.prog


WARM_UP_COVERS = """
import importlib, pkgutil, sys
from numba.core.registry import CPUDispatcher
import ctrqp
from ctrqp.cli.common import warm_up
from ctrqp.scenario import load_scenario

modules = [importlib.import_module(m.name) for m in pkgutil.walk_packages(ctrqp.__path__,
           "ctrqp.") if not m.name.startswith(("ctrqp.cli", "ctrqp.__main__"))]
def signatures():
    return {f"{m.__name__}.{k}": len(v.signatures) for m in modules
            for k, v in vars(m).items() if isinstance(v, CPUDispatcher)}
new = set()
for name in ("square", "obstacle", "load"):
    scn = load_scenario(f"tasks/{name}.toml")
    warm_up(scn)
    before = signatures()
    scn.compare()
    after = signatures()
    new |= {k for k in after if after[k] != before[k]}
print(len(signatures()), sorted(new))
"""


@pytest.mark.slow
def test_warm_up_compiles_every_kernel_a_run_uses():
    """Timings and ETAs exclude compilation: after the CLI's warm-up for a shipped scenario,
    running it with every controller loads or compiles no kernel of any ctrqp module (a fresh
    process)."""
    out = subprocess.run([sys.executable, "-c", WARM_UP_COVERS], capture_output=True,
                         text=True, timeout=900, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    kernels, new = out.stdout.strip().splitlines()[-1].split(" ", 1)
    assert int(kernels) > 100 and new == "[]", out.stdout[-2000:]


def test_bench_flags_given_as_zero_are_passed():
    from ctrqp.cli import build_parser
    from ctrqp.cli.benchmarks import _given

    args = build_parser().parse_args(["bench", "hessian", "--subset", "0", "--seed", "0"])
    assert _given(args, "subset", "seed", "samples", "legacy") == {"subset": 0, "seed": 0}
