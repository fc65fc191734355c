"""The controller benchmarks run end to end on small sets: ``ctrqp bench endurance``,
``scenarios`` and ``qp`` (their results are checked for content, never for time)."""

from __future__ import annotations

import json

import numpy as np

from ctrqp.bench import endurance, qp, scenarios
from ctrqp.cli import main


def test_endurance_one_loop(capsys):
    result = endurance.bench_endurance(loops=1, quiet=True)
    assert set(result["controllers"]) == {"tsgp", "qp"}
    for run in result["controllers"].values():
        assert run["completed"] and run["stopped"] is None
        (loop,) = run["loops"]
        assert loop["inside"] and 0.0 < loop["max_error"] < 1e-4
        assert loop["step_ms"] > 0.0 and loop["rss_mb"] > 0.0
    text = endurance.table(result)
    assert "loops completed 1/1" in text and "joints inside every step" in text


def test_scenarios_one_case_each(tmp_path, capsys):
    out = tmp_path / "scenarios.json"
    assert main(["bench", "scenarios", "--samples", "1", "--workers", "1", "--quiet",
                 "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert [r["scenario"] for r in result["records"]] == list(scenarios.SCENARIOS)
    for name in scenarios.SCENARIOS:
        summary = result["summary"][name]
        assert summary["cases"] == 1 and "tsgp" in summary["controllers"]
        tsgp = summary["controllers"]["tsgp"]
        assert tsgp["completed"] == 1 and tsgp["joint_space_stops"] == 0
        for goal, fraction in summary["goals"].items():  # a case misses a goal or meets it
            if goal in summary["misses"]:
                assert summary["misses"][goal] == ([] if fraction == 1.0 else [0])
    again = scenarios.bench_scenarios(samples=1, workers=1, quiet=True,
                                      scenarios=("square",))
    first = next(r for r in result["records"] if r["scenario"] == "square")
    assert again["records"][0]["q0"] == first["q0"]  # deterministic for a seed


def test_qp_backends_on_hard_problems():
    result = qp.bench_qp(samples=3, quiet=True, backends=["daqp", "quadprog"])
    summary = result["summary"]
    assert len(result["rows"]) == 3 and summary["feasible"] >= 1
    for name in ("daqp", "quadprog"):
        assert summary[name]["failures_on_feasible"] == 0
        assert summary[name]["max_violation"] <= 1e-8
        assert summary[name]["max_disagreement"] <= 1e-6
    answers = [r["answers"] for r in result["rows"] if r["feasible"]]
    for a in answers:
        np.testing.assert_allclose(a["daqp"]["qdot"], a["quadprog"]["qdot"], rtol=1e-6,
                                   atol=1e-9)
    assert "daqp" in qp.table(result)


def test_perturbed_cases_start_at_their_loaded_tip():
    """The path of a case starts at the start tip under the case's own load, as the task
    file's ``origin = "tip"`` says (the load is perturbed, so is that tip)."""
    from ctrqp.scenario import load_scenario

    base = load_scenario(scenarios.TASKS / "load.toml")
    first_step = np.linalg.norm(base.trajectory.points[0] - base.tip0)  # 15 mm / 20 points
    for tier in scenarios.TIERS:
        for case in range(3):
            scn, _ = scenarios.draw("load", tier, 0, case)
            tip = scn.robot.solve(scn.q0, scn.wrench).tip_position
            np.testing.assert_allclose(scn.tip0, tip, atol=1e-12)
            assert np.linalg.norm(scn.trajectory.points[0] - tip) <= 1.5 * first_step + 1e-12


def test_barrier_layouts_example(tmp_path):
    import importlib.util

    path = scenarios.TASKS.parent / "examples" / "barrier_layouts.py"
    spec = importlib.util.spec_from_file_location("barrier_layouts", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    runs = example.run(2)
    assert [r["case"] for r in runs] == [0, 1]
    for r in runs:
        m = r["metrics"]["qp-barrier"]
        assert r["results"]["qp-barrier"].completed and m["min_obstacle_distance"] > 0.0
    fig = example.figure(runs)
    assert [ax.get_title() for ax in fig.axes][:2] == [
        "(A) smallest clearance (below 0: inside)", "(B) largest position error"]
