"""Robots with 2 and 4 tubes end to end: solve, kinematics with Hessians, every solver, the
loop, a task file with its own tubes, ``ctrqp info``."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

import ctrqp
from ctrqp import finite_difference as fd
from ctrqp.cli import main
from ctrqp.configuration import Configuration
from ctrqp.control import simulate
from ctrqp.scenario import parse_scenario
from ctrqp.scene import Trajectory
from ctrqp.solvers import make_solver
from ctrqp.tasks import JointLimits, Manipulability, TipPosition

try:
    from reference import reference_tip
except ImportError:  # tests/ imported as a package
    from tests.reference import reference_tip

PRESETS = {"two_tube": ctrqp.two_tube_robot, "four_tube": ctrqp.four_tube_robot}
CONTROLLERS = ["rr", "dls", "tsgp", *(f"qp:{b}" for b in qpsolvers.available_solvers)]


@pytest.fixture(scope="module", params=list(PRESETS))
def case(request):
    robot = PRESETS[request.param]()
    n = robot.n
    alpha = np.linspace(-1.0, 2.0, n)  # curved sections overlap: torsion present
    gamma = np.full(n, 0.045)
    q = robot.q_from(alpha, gamma, strict=True)
    return robot, q


def test_presets_are_documented_tube_sets():
    two, four = ctrqp.two_tube_robot(), ctrqp.four_tube_robot()
    paper = ctrqp.paper_robot()
    assert two.n == 2 and two.tubes == paper.tubes[:2]
    assert four.n == 4 and four.tubes[:3] == paper.tubes
    assert four.tubes[3].outer_diameter == pytest.approx(2.0e-3)
    for robot in (two, four):
        rng = np.random.default_rng(0)
        for _ in range(20):
            robot.check_q(robot.random_q(rng), strict=True)


def test_solve_matches_the_independent_reference(case):
    robot, q = case
    w = np.array([0.05, -0.02, -0.1, 0.0, 0.001, 0.0])
    shape = robot.solve(q, w)
    g, yu = reference_tip(robot, q, w, shape.y_u0)
    np.testing.assert_allclose(shape.tip_position, g[:3, 3], atol=1e-6)
    np.testing.assert_allclose(shape.y_u0, yu, rtol=1e-5, atol=1e-6)
    assert shape.y_u0.shape == (robot.n + 2,)
    assert shape.theta.shape[1] == robot.n - 1 and shape.torsion.shape[1] == robot.n


def test_kinematics_with_hessians_against_differences(case):
    robot, q = case
    kin = robot.kinematics(q, hessians=True)
    nq = robot.dof
    assert kin.J.shape == (6, nq) and kin.dJ.shape == (6, nq, nq) and kin.dC.shape == (6, 6, nq)
    J, _, Jp = fd.bvp_jacobians(robot, q, h=1e-6, guess=kin.shape)
    np.testing.assert_allclose(kin.Jp, Jp, atol=1e-6 * np.abs(Jp).max())
    np.testing.assert_allclose(kin.J, J, atol=1e-6 * np.abs(J).max())
    h = 1e-5
    for k in (0, nq - 1):  # the first rotation and the outermost translation
        e = np.zeros(nq)
        e[k] = h
        plus = robot.kinematics(q + e, guess=kin.shape).Jp
        minus = robot.kinematics(q - e, guess=kin.shape).Jp
        np.testing.assert_allclose(kin.dJp[:, :, k], (plus - minus) / (2 * h),
                                   atol=1e-5 * np.abs(kin.dJp).max())


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_every_solver(case, controller):
    robot, q = case
    cfg = Configuration(robot, q)
    stack = [TipPosition(cfg.tip + np.array([0.0005, -0.0003, 0.0002])), JointLimits(robot),
             Manipulability("vmi", gain=0.2, adaptive=True)]
    out = make_solver(controller).solve(cfg, stack, 0.5)
    assert out.qdot.shape == (robot.dof,) and np.all(np.isfinite(out.qdot))
    nxt = cfg.integrate(out.qdot, 0.5)
    before = np.linalg.norm(cfg.tip - stack[0].target)
    after = np.linalg.norm(nxt.tip - stack[0].target)
    assert after < (0.7 if controller == "dls" else 0.05) * before  # DLS trades tracking


def test_closed_loop(case):
    robot, q = case
    tip0 = robot.solve(q).tip_position
    traj = Trajectory.line(tip0, tip0 + np.array([0.002, 0.001, 0.0]), 6)
    stack = [TipPosition(), JointLimits(robot), Manipulability("vmi", gain=0.2, adaptive=True)]
    res = simulate(robot, q, traj, stack, "tsgp")
    assert res.completed and res.q.shape == (6, robot.dof)
    # one step crosses a curvature transition (a kink of the map q -> tip): 0.2 mm there
    assert res.metrics()["max_position_error"] < 5e-4
    assert res.metrics()["final_position_error"] < 1e-4


def test_task_file_with_its_own_tubes(case):
    robot, _ = case
    tubes = [{"inner_diameter": t.inner_diameter, "outer_diameter": t.outer_diameter,
              "straight_length": t.straight_length, "curved_length": t.curved_length,
              "curvature": t.curvature, "youngs_modulus": t.youngs_modulus,
              "shear_modulus": t.shear_modulus, "gamma_min": t.gamma_min,
              "gamma_max": t.gamma_max} for t in robot.tubes]
    data = {"robot": {"tubes": tubes}, "start": {"alpha": [0.3] * robot.n,
                                                 "gamma": [0.045] * robot.n},
            "trajectory": {"type": "line", "origin": "tip", "end": [0.002, 0.0, 0.0],
                           "points": 4},
            "tasks": [{"type": "tip_position"}, {"type": "joint_limits"},
                      {"type": "manipulability", "kind": "vmi", "gain": 0.2,
                       "controllers": ["tsgp"]}],
            "controllers": [{"type": "rr"}, {"type": "tsgp"}, {"type": "qp"}]}
    scn = parse_scenario(data, source="ntubes.toml")
    assert scn.robot.n == robot.n and scn.robot.tubes == robot.tubes
    for name, res in scn.compare().items():
        assert res.completed, name
        assert res.q.shape == (4, robot.dof)


@pytest.mark.parametrize("name", list(PRESETS))
def test_info(name, capsys):
    assert main(["info", "--preset", name, "--quiet"]) == 0
    out = capsys.readouterr().out
    n = PRESETS[name]().n
    assert f"gamma = {[60.0] * n} mm" in out
    assert main(["info", "--preset", name, "--gamma", "0.05"]) == 2
    assert f"needs {n} values" in capsys.readouterr().err


@pytest.mark.parametrize("name", list(PRESETS))
def test_benchmarks(name, tmp_path):
    """Every mechanics benchmark and the step benchmark run on the preset (``--preset``)."""
    import json

    from ctrqp import bench
    from ctrqp.bench.accuracy import accuracy
    from ctrqp.bench.stability import bench_stability
    from ctrqp.bench.step import bench_step

    out = tmp_path / "fk.json"
    assert main(["bench", "fk", "--preset", name, "--samples", "2", "--quiet",
                 "--json", str(out)]) == 0
    fk = json.loads(out.read_text())
    assert fk["preset"] == name and fk["ctrqp"]["tip_error_m"]["max"] < 1e-8
    warm = fk["ctrqp"]["warm_ms"]  # the halves' times are the warm solves' of each half
    halves = [fk["ctrqp"][k]["max"] for k in ("warm_unloaded_ms", "warm_loaded_ms")]
    assert max(halves) == warm["max"] and min(halves) <= warm["median"] <= max(halves)
    legacy = bench.fk(samples=2, quiet=True, preset=name, legacy=True)
    assert legacy["set"] == "legacy" and legacy["ctrqp"]["tip_error_m"]["max"] < 1e-8
    hs = bench.hessian(samples=2, subset=1, workers=1, quiet=True, preset=name)
    assert hs["solved"] == 2 and hs["columns"]["DP 9mm"]["max_rel_error"] < 1e-5
    step = bench_step(samples=2, backends=["daqp"], preset=name)
    assert step["preset"] == name
    assert all(r["failures"] == 0 and r["step"]["n"] == 2 for r in step["solvers"].values())
    stab = bench_stability(samples=2, quiet=True, preset=name)
    assert stab["preset"] == name and stab["hessian_set_ms"]["median"] > 0.0
    acc = accuracy(samples=1, steps=(0.009,), workers=1, quiet=True, preset=name)
    assert acc["table"]["ctrqp 9mm"]["tip"] < 1e-8
    assert acc["worst_case"]["ctrqp 9mm"] == dict.fromkeys(("tip", "J", "C", "dJ", "dC"), 0)
