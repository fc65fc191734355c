"""The closed loop, its records, and the paper's qualitative claims (Section V) on the shipped
scenarios, asserted on the recorded numbers."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import ctrqp
from ctrqp.errors import NoSolutionFound, SceneError, SimulationError, TargetReachWarning
from ctrqp.scenario import load_scenario
from ctrqp.simulation import SimulationResult, Trajectory, simulate
from ctrqp.solvers import QP, RR, TSGP
from ctrqp.tasks import JointLimits, Manipulability, TipPosition

TASKS = Path(__file__).resolve().parents[1] / "tasks"


@pytest.fixture(scope="module")
def robot():
    return ctrqp.paper_robot()


@pytest.fixture(scope="module")
def start(robot):
    q0 = robot.q_from(np.deg2rad([0.0, 40.0, -20.0]), [0.05, 0.06, 0.05])
    return q0, robot.solve(q0).tip_position


# ------------------------------------------------------------------ trajectories
def test_trajectory_constructors():
    t = Trajectory.line([0, 0, 0], [0.003, 0, 0], 3)
    np.testing.assert_allclose(t.points, [[0.001, 0, 0], [0.002, 0, 0], [0.003, 0, 0]])
    t = Trajectory.polyline([[0, 0, 0], [1, 0, 0], [1, 1, 0]], 2, closed=True)
    assert len(t) == 6 and t.corners == (1, 3, 5)
    np.testing.assert_allclose(t.points[[1, 3, 5]], [[1, 0, 0], [1, 1, 0], [0, 0, 0]])
    t = Trajectory.circle([1, 0, 0.5], [0, 0, 0], [0, 0, 1], 4)  # the axis through 0
    np.testing.assert_allclose(t.points, [[0, 1, 0.5], [-1, 0, 0.5], [0, -1, 0.5], [1, 0, 0.5]],
                               atol=1e-15)
    for bad in (dict(start=[0, 0, 1]), dict(axis=[0, 0, 0]), dict(points=2),
                dict(start=[1, 0]), dict(center=[np.nan, 0, 0]), dict(axis="up")):
        args = {"start": [1, 0, 0], "center": [0, 0, 0], "axis": [0, 0, 1], "points": 4, **bad}
        with pytest.raises(SceneError):
            Trajectory.circle(**args)
    with pytest.raises(ValueError):
        Trajectory(np.zeros((3, 2)))
    with pytest.raises(ValueError):
        Trajectory([[0, 0, np.nan]])


# ------------------------------------------------------------------ one run
def test_simulate_records_every_step(robot, start):
    q0, p0 = start
    traj = Trajectory.line(p0, p0 + np.array([0.004, 0.0, 0.002]), 8)
    res = simulate(robot, q0, traj, [TipPosition(), JointLimits(robot)], "rr",
                   scenario="unit")
    n = 8
    assert res.completed and res.steps == n and res.error is None
    assert res.controller == "rr" and res.scenario == "unit" and res.dt == 0.5
    assert res.q.shape == res.qdot.shape == (n, 6)
    assert res.tip.shape == res.target.shape == (n, 3)
    for name in ("position_error", "vmi", "vmi_weighted", "oriented_vmi", "oriented_cmi",
                 "obstacle_distance", "solve_time", "alpha", "residual", "n_active"):
        assert getattr(res, name).shape == (n,), name
    assert len(res.backbones) == n and res.tip_jacobian.shape == (n, 3, 6)
    # the loop's bookkeeping: q_k+1 = q_k + dt q-dot_k, error = |tip - target|
    np.testing.assert_allclose(res.q[0], q0 + 0.5 * res.qdot[0], atol=1e-15)
    np.testing.assert_allclose(np.diff(res.q, axis=0), 0.5 * res.qdot[1:], atol=1e-15)
    np.testing.assert_allclose(res.position_error, np.linalg.norm(res.tip - res.target,
                                                                  axis=1))
    np.testing.assert_allclose(res.target, traj.points)
    for k in (0, n - 1):
        shape = robot.solve(res.q[k])
        np.testing.assert_allclose(res.tip[k], shape.tip_position, atol=1e-9)
        np.testing.assert_allclose(res.backbones[k][-1], res.tip[k])
    # dead-beat RR tracks a 0.56 mm step to well under its size
    assert res.metrics()["max_position_error"] < 1e-4
    assert np.all(res.n_active == 3)  # the three tip rows
    assert res.active[0] == ["tip:x", "tip:y", "tip:z"]
    assert np.all(np.isnan(res.oriented_vmi)) and np.all(np.isnan(res.obstacle_distance))
    assert np.all(res.vmi > 0) and np.all(res.vmi_weighted > 0)
    assert np.all(res.vmi_weighted <= res.vmi)  # the weights are >= 1
    assert res.finite()


def test_result_json_round_trip(robot, start, tmp_path):
    q0, p0 = start
    traj = Trajectory.line(p0, p0 + np.array([0.0, 0.002, 0.0]), 3)
    res = simulate(robot, q0, traj, [TipPosition(), JointLimits(robot)], RR(),
                   controller="my-rr")
    path = tmp_path / "run.json"
    res.save_json(path, include_shapes=True)
    data = json.loads(path.read_text())
    assert data["controller"] == "my-rr"
    assert data["metrics"]["steps"] == 3 and data["metrics"]["completed"] is True
    assert data["oriented_vmi"] == [None, None, None]  # NaN -> null
    assert data["metrics"]["min_obstacle_distance"] is None
    back = SimulationResult.load_json(path)
    for name in ("q", "qdot", "tip", "target", "position_error", "vmi", "vmi_weighted",
                 "oriented_cmi", "solve_time", "tip_jacobian"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    assert np.all(np.isnan(back.oriented_vmi))
    np.testing.assert_array_equal(back.backbones[-1], res.backbones[-1])
    assert back.metrics() == {**res.metrics(), "wall_time": back.wall_time}


class FailingSolver(RR):
    """Answers like RR, then gives up at step ``at``."""

    def __init__(self, at: int):
        super().__init__()
        self.at, self.calls = at, 0

    def solve(self, state, stack, dt):
        if self.calls == self.at:
            raise NoSolutionFound("singular rows (test)")
        self.calls += 1
        return super().solve(state, stack, dt)


def test_failed_step_keeps_the_partial_result(robot, start):
    q0, p0 = start
    traj = Trajectory.line(p0, p0 + np.array([0.003, 0.0, 0.0]), 6)
    with pytest.raises(SimulationError) as info:
        simulate(robot, q0, traj, [TipPosition(), JointLimits(robot)], FailingSolver(2),
                 controller="flaky")
    err = info.value
    assert err.step == 2
    assert "step 2 of 6" in str(err) and "singular rows (test)" in str(err)
    assert "flaky" in str(err)
    res = err.result
    assert res.steps == 2 and not res.completed and res.failed_step == 2
    assert res.metrics()["completed"] is False and res.metrics()["steps"] == 2
    # without raising, the same partial result comes back
    res2 = simulate(robot, q0, traj, [TipPosition(), JointLimits(robot)], FailingSolver(2),
                    raise_on_failure=False)
    assert res2.steps == 2 and "step 2" in res2.error
    np.testing.assert_array_equal(res2.q, res.q)


def test_the_guard_keeps_every_step_in_the_joint_space(robot, start):
    """0.5 m ahead: the paper's RR asks for a step far out of the joint space; the guard
    scales it back (an event), the run goes on, the joints stay inside."""
    q0, p0 = start
    traj = Trajectory([p0 + np.array([0.0, 0.0, 0.5])] * 3)
    with pytest.warns(TargetReachWarning, match="500 mm at step 0"):
        res = simulate(robot, q0, traj, [TipPosition(), JointLimits(robot)], RR(limits=False))
    assert res.completed and res.metrics()["guard_events"] >= 1
    assert np.all(res.guard <= 1.0) and np.any(res.guard < 1.0)
    for q in res.q:
        robot.check_q(q, strict=True)
    np.testing.assert_allclose(res.q[0], q0 + 0.5 * res.qdot[0], atol=1e-15)  # applied speed


def test_limits_keep_the_joints_inside(robot):
    """Retracting the tip along its axis drives gamma_1 and gamma_3 to their lower limit: the
    QP (hard limits) and the limit-safe RR and TSGP (saturation) hold every gamma inside
    [gamma_min, gamma_max] by construction; the paper's forms are held by the guard."""
    q0 = robot.q_from(np.deg2rad([0.0, 40.0, -20.0]), [0.03, 0.05, 0.05])
    shape = robot.solve(q0)
    p0, axis = shape.tip_position, shape.rotations[-1][:, 2]
    traj = Trajectory.line(p0, p0 - 0.04 * axis, 20)
    lo, hi = robot.gamma_limits
    out = {}
    for c, solver in (("rr", RR()), ("tsgp", TSGP()), ("qp", QP()),
                      ("paper-rr", RR(limits=False)), ("paper-tsgp", TSGP(limits=False))):
        stack = [TipPosition(), JointLimits(robot, hard=True)]
        if "rr" not in c:
            stack.append(Manipulability("vmi", weighted=True, gain=20.0, adaptive=2.0))
        out[c] = simulate(robot, q0, traj, stack, solver, raise_on_failure=False)
    for c, res in out.items():
        assert res.completed and res.finite(), c
        gamma = np.array([robot.exposed_lengths(q) for q in res.q])
        assert np.all(gamma >= lo + 0.49e-4) and np.all(gamma <= hi - 0.49e-4), c
    for c in ("rr", "tsgp", "qp"):  # by construction: no guard event
        gamma = np.array([robot.exposed_lengths(q) for q in out[c].q])
        assert np.all(gamma >= lo + 0.99e-4), c
        assert np.min(gamma[:, 0]) < lo[0] + 1e-3, c  # the limit was reached and held
        assert out[c].metrics()["guard_events"] == 0, c
    assert any("joint_limits:gamma_1_min" in a for a in out["qp"].active)
    assert out["paper-tsgp"].metrics()["guard_events"] > 0


# ------------------------------------------------------------------ the paper's scenarios
@pytest.fixture(scope="module")
def square():
    scn = load_scenario(TASKS / "square.toml")
    return scn, scn.compare()


@pytest.fixture(scope="module")
def obstacle():
    scn = load_scenario(TASKS / "obstacle.toml")
    return scn, scn.compare()


@pytest.fixture(scope="module")
def load():
    scn = load_scenario(TASKS / "load.toml")
    return scn, scn.compare()


@pytest.mark.parametrize("which", ["square", "obstacle", "load"])
def test_every_controller_completes_without_nan(which, request):
    scn, results = request.getfixturevalue(which)
    assert set(results) == {c.name for c in scn.controllers}
    lo, hi = scn.robot.gamma_limits
    for name, res in results.items():
        assert res.completed, res.error
        assert res.steps == len(scn.trajectory)
        assert res.finite(), name
        m = res.metrics()
        for key in ("mean_position_error", "max_position_error", "final_position_error",
                    "min_index", "mean_index", "peak_joint_speed"):
            assert m[key] is not None and math.isfinite(m[key]), (name, key)
        if res.has_obstacles:
            assert np.all(np.isfinite(res.obstacle_distance))
            assert np.all(np.isfinite(res.oriented_vmi))
    # the QP honours the hard joint limits in every scenario
    qp = next(r for n, r in results.items() if n.startswith("qp"))
    gamma = np.array([scn.robot.exposed_lengths(q) for q in qp.q])
    assert np.all(gamma > lo) and np.all(gamma < hi)
    # without active inequalities the QP is TSGP (eq. GPM_equation)
    if not any(":gamma_" in a or ":beta_" in a for step in qp.active for a in step):
        np.testing.assert_allclose(qp.qdot, results["tsgp"].qdot, atol=1e-8)


def test_square_claims(square):
    """Scenario 1: TSGP keeps a higher (joint-limit weighted) tip VMI than RR and DLS along the
    path and a lower max position error than both.

    The 0.1 claim that RR's joint speeds spike near a corner relied on RR leaving the joint
    space: from step 37 its step pushes tube 2's base past tube 3's (the base order
    ``beta_2 <= beta_3`` of Section IV-A). In the joint space the paper's RR stops at that
    limit (the guard scales its steps away) and the limit-safe RR saturates it.
    """
    scn, r = square
    rr, dls, tsgp = r["rr"], r["dls"], r["tsgp"]
    assert scn.index == "vmi_weighted"
    m = {k: v.metrics() for k, v in r.items()}
    # higher VMI along the path: on average, at its lowest, and over most of the steps
    for other in ("rr", "dls"):
        assert m["tsgp"]["mean_index"] > 1.1 * m[other]["mean_index"], other
        assert m["tsgp"]["min_index"] > 2.0 * m[other]["min_index"], other
    assert np.mean(tsgp.index > rr.index) > 0.6
    assert np.mean(tsgp.index > dls.index) > 0.6
    # tracking: TSGP's worst error is far below DLS's and RR's
    assert m["tsgp"]["max_position_error"] < 0.2 * m["dls"]["max_position_error"]
    assert m["tsgp"]["max_position_error"] < 0.2 * m["rr"]["max_position_error"]
    assert m["tsgp"]["max_position_error"] < 1e-3  # sub-millimetre everywhere
    assert m["tsgp"]["guard_events"] == 0 and m["rr"]["guard_events"] == 0
    # the paper's RR runs into the base order at step 37 and is held there by the guard
    paper_rr = simulate(scn.robot, scn.q0, scn.trajectory, scn.build_stack("rr"),
                        RR(limits=False), index=scn.index)
    assert paper_rr.completed and int(np.argmax(paper_rr.guard < 1.0)) == 37
    assert paper_rr.metrics()["max_position_error"] > 10 * m["rr"]["max_position_error"]
    # and DLS's damping trades speed for error
    assert dls.joint_speed.max() < rr.joint_speed.max()
    assert m["dls"]["mean_position_error"] > m["rr"]["mean_position_error"]


def test_obstacle_claims(obstacle):
    """Scenario 2: TSGP keeps the body off the obstacle; RR and DLS hit it or pass within the
    avoidance threshold."""
    scn, r = obstacle
    threshold = next(t.options["threshold"] for t in scn.tasks
                     if t.kind == "obstacle_avoidance")
    m = {k: v.metrics() for k, v in r.items()}
    assert m["tsgp"]["min_obstacle_distance"] > 0.0
    for other in ("rr", "dls"):
        assert m[other]["min_obstacle_distance"] < threshold, other
        assert m[other]["min_obstacle_distance"] < m["tsgp"]["min_obstacle_distance"], other
    # and it does so while tracking the tip trajectory (one ~1.7 mm blip as the rows engage)
    assert m["tsgp"]["max_position_error"] < 2.5e-3
    assert m["tsgp"]["mean_position_error"] < 0.5e-3
    assert m["tsgp"]["mean_position_error"] < m["rr"]["mean_position_error"]


def test_load_claims(load):
    """Scenario 3: under F = [0, 0, -0.25] N, TSGP's final position error is lower than RR's
    and DLS's."""
    scn, r = load
    np.testing.assert_array_equal(scn.wrench[:3], [0.0, 0.0, -0.25])
    m = {k: v.metrics() for k, v in r.items()}
    for other in ("rr", "dls"):
        assert m["tsgp"]["final_position_error"] < 0.1 * m[other]["final_position_error"]
        assert m["tsgp"]["mean_position_error"] < m[other]["mean_position_error"]
    # TSGP lowers the oriented compliance along -e3 relative to RR / DLS
    assert m["tsgp"]["index_sense"] == "min"
    for other in ("rr", "dls"):
        assert r["tsgp"].index[-1] < r[other].index[-1]
        assert m["tsgp"]["mean_index"] < m[other]["mean_index"]


# ------------------------------------------------------------------ examples
@pytest.mark.parametrize("script", ["compose_tasks.py", "qp_joint_limits.py"])
def test_examples_run(script, capsys):
    import runpy

    ns = runpy.run_path(str(TASKS.parent / "examples" / script), run_name="example")
    results = ns["main"]([])
    out = capsys.readouterr().out
    assert out
    if script == "compose_tasks.py":
        rr, tsgp = results["rr"], results["tsgp"]
        assert tsgp["position_error"].max() < rr["position_error"].max()
        assert tsgp["vmi_weighted"].mean() > rr["vmi_weighted"].mean()
    else:  # every QP backend and TSGP reach every target, inside the limits
        for name, rec in results.items():
            if name != "rr":
                assert np.all(rec["errors"] <= 1e-4), name
            assert np.all(rec["gamma"] >= 0.01), name
        assert "qp:" in out and "reached 20/20" in out


def test_circle_example_file():
    """``examples/circle.toml`` (four tubes, a circle twice round, no ``[metrics]``): every
    controller completes and tracks, the compared index is the unweighted tip VMI the
    objective climbs, and TSGP's mean is above RR's."""
    scn = load_scenario(TASKS.parent / "examples" / "circle.toml")
    assert scn.robot.n == 4 and len(scn.trajectory) == 60 and scn.index == "vmi"
    runs = scn.compare()
    for name, res in runs.items():
        assert res.completed and res.steps == 60, name
        assert res.arrays["position_error"].max() < 1e-4, name
    assert np.mean(runs["tsgp"].index) > np.mean(runs["rr"].index)


def test_simulate_compares_the_index_the_stack_climbs(robot, start):
    """``simulate(..., index="auto")`` (the default) records as the run's index the one its
    objective climbs, with that index's sense; a given index wins."""
    q0, p0 = start
    traj = Trajectory.line(p0, p0 + np.array([0.001, 0.0, 0.0]), 2)
    cases = [([TipPosition(), JointLimits(robot)], {}, ("vmi_weighted", "max")),
             ([TipPosition(), Manipulability("vmi", gain=1.0)], {}, ("vmi", "max")),
             ([TipPosition(), Manipulability("compliance", gain=-1.0)], {},
              ("oriented_cmi", "min")),
             ([TipPosition(), Manipulability("vmi", gain=1.0)], {"index": "stability"},
              ("stability", "max"))]
    for stack, kwargs, expected in cases:
        res = simulate(robot, q0, traj, stack, "tsgp", wrench=[0, 0, -0.05, 0, 0, 0], **kwargs)
        assert (res.index_name, res.index_sense) == expected
    with pytest.raises(ValueError, match="'auto' or one of"):
        simulate(robot, q0, traj, [TipPosition()], "tsgp", index="nope")
