"""The controller benchmarks run end to end on small sets: ``ctrqp bench endurance``,
``scenarios`` and ``qp`` (their results are checked for content, never for time)."""

from __future__ import annotations

import json

import numpy as np
import pytest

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
        record = next(r for r in result["records"] if r["scenario"] == name)
        for c, row in summary["controllers"].items():  # one case: its run's peaks
            run = record["controllers"][c]
            assert run["peak_rotation_speed"] >= 0.0 and run["peak_translation_speed"] >= 0.0
            assert row["peak_rotation_speed_median"] == row["peak_rotation_speed_max"] \
                == run["peak_rotation_speed"]
            assert row["fastest_case"] == 0
            assert row["peak_translation_speed_max"] == run["peak_translation_speed"]
    text = scenarios.table(result)
    assert "peak w" in text and "TSGP's fastest joint rotation on feasible cases" in text
    again = scenarios.bench_scenarios(samples=1, workers=1, quiet=True,
                                      scenarios=("square",))
    first = next(r for r in result["records"] if r["scenario"] == "square")
    assert again["records"][0]["q0"] == first["q0"]  # deterministic for a seed


def test_summary_peak_speeds_over_cases():
    """Median and largest peak rotation speed, the case of the largest, the largest peak
    translation speed; runs that recorded no step (None) are left out."""
    def run(rot, tra):
        return {"completed": True, "error": None, "joint_space_stop": False,
                "guard_events": 0, "max_error": 1e-5, "final_error": 1e-6, "mean_index": 1.0,
                "min_index": 1.0, "min_distance": None, "peak_rotation_speed": rot,
                "peak_translation_speed": tra}

    peaks = [(0.3, 1e-3), (2.0, 4e-4), (None, None), (0.1, 2e-3)]
    records = [{"scenario": "square", "case": k,
                "controllers": {"tsgp": run(*p), "rr": run(0.5, 1e-3)}}
               for k, p in enumerate(peaks)]
    records[1]["controllers"]["tsgp"]["max_error"] = 0.1  # case 1: nobody tracks it
    records[1]["controllers"]["rr"]["max_error"] = 0.1
    summary = scenarios.summarise(records)["square"]
    row = summary["controllers"]["tsgp"]
    assert row["peak_rotation_speed_median"] == 0.3
    assert row["peak_rotation_speed_max"] == 2.0 and row["fastest_case"] == 1
    assert row["peak_translation_speed_max"] == 2e-3
    assert summary["feasible"] == 3
    assert summary["tsgp_fastest_feasible"] == {"peak_rotation_speed": 0.3, "case": 0}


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


def test_velocity_limits_example_bounds_the_joint_speeds():
    """The example's limits hold on the case where TSGP's plans turn the tubes fastest: the
    limit-safe TSGP and the QPs honour them over every interval, re-plans included; TSGP and
    the barrier QP complete it, and the QP with the paper's hard rows completes it or names
    the rows it cannot meet."""
    import importlib.util

    path = scenarios.TASKS.parent / "examples" / "velocity_limits.py"
    spec = importlib.util.spec_from_file_location("velocity_limits", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    rows = example.run("obstacle:mild:0:8", 0.5, 0.005)
    assert [(r["stack"], r["controller"]) for r in rows] == [
        (stack, c) for stack in ("as drawn", "with limits") for c in ("tsgp", "qp", "qp-barrier")]
    for r in rows[3:]:
        m, result = r["metrics"], r["result"]
        assert m["peak_rotation_speed"] <= 0.5 * (1 + 1e-9)
        assert m["peak_translation_speed"] <= 0.005 * (1 + 1e-9)
        if r["controller"] != "qp":
            assert result.completed and m["max_position_error"] < 5e-3
        elif not result.completed:
            assert "NoSolutionFound" in result.error and "velocity_limits" in result.error


def test_case_spec_draws_the_benchmark_case_or_names_what_is_wrong():
    from ctrqp.bench.cases import case

    scn = case("load:mild:0:3")
    np.testing.assert_array_equal(scn.q0, scenarios.draw("load", "mild", 0, 3)[0].q0)
    for spec, text in (("load:mild:0", "SCENARIO:TIER:SEED:N"), ("lod:mild:0:0", "square, "),
                       ("load:mild:x:0", "integers"), ("load:mild:0:-1", ">= 0")):
        with pytest.raises(ValueError, match=text):
            case(spec)
