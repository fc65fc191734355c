"""Task files: parsing, defaults, geometry, and clear errors for malformed files."""

from __future__ import annotations

import copy
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

import ctrqp
from ctrqp.errors import ScenarioError
from ctrqp.scenario import load_scenario, parse_scenario
from ctrqp.scene import Cuboid, PointCloud
from ctrqp.tasks import task_types

TASKS = Path(__file__).resolve().parents[1] / "tasks"
SHIPPED = ("square", "obstacle", "load", "stability")


def minimal() -> dict:
    return {
        "start": {"alpha_deg": [0.0, 30.0, -30.0], "gamma": [0.06, 0.06, 0.06]},
        "trajectory": {"type": "line", "origin": "tip", "end": [0.003, 0.0, 0.0],
                       "points": 3},
        "tasks": [{"type": "tip_position"}, {"type": "joint_limits"}],
    }


def with_(data: dict, path: str, value) -> dict:
    """A deep copy of ``data`` with the dotted ``path`` set (``tasks.1.gain``)."""
    out = copy.deepcopy(data)
    node = out
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node.setdefault(k, {})
    last = keys[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return out


def error_of(data: dict) -> str:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, source="bad.toml")
    msg = str(info.value)
    assert msg.startswith("bad.toml: "), msg
    return msg


# ------------------------------------------------------------------ shipped files
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_task_files_load(name):
    scn = load_scenario(TASKS / f"{name}.toml")
    assert scn.name == name
    assert scn.description
    assert scn.dt == 0.5  # the paper: one iteration of 0.5 s per trajectory point
    assert scn.robot.name == "paper"
    assert 10 <= len(scn.trajectory) <= 120  # modest, so the test suite stays fast
    assert [c.kind for c in scn.controllers][:3] == ["rr", "dls", "tsgp"]
    assert any(c.kind == "qp" for c in scn.controllers)
    for c in scn.controllers:
        stack = scn.build_stack(c)
        assert stack[0].__class__.__name__ == "TipPosition"
    lo, hi = scn.robot.gamma_limits
    gamma = scn.robot.exposed_lengths(scn.q0)
    assert np.all(gamma > lo) and np.all(gamma < hi)


def test_square_file_is_a_closed_square_from_the_start_tip():
    scn = load_scenario(TASKS / "square.toml")
    pts = scn.trajectory.points
    assert len(scn.trajectory.corners) == 4
    corners = pts[list(scn.trajectory.corners)]
    np.testing.assert_allclose(corners[-1], scn.tip0, atol=1e-12)  # back to the start
    sides = np.linalg.norm(np.diff(np.vstack([scn.tip0, corners]), axis=0), axis=1)
    np.testing.assert_allclose(sides, 0.030, atol=1e-12)
    edges = np.diff(np.vstack([scn.tip0, corners]), axis=0)
    for a, b in itertools.pairwise(edges):  # 90-degree turns
        assert abs(a @ b) < 1e-15
    assert np.ptp(pts[:, 2]) < 1e-15  # in a horizontal plane


def test_obstacle_and_load_files():
    obs = load_scenario(TASKS / "obstacle.toml")
    assert len(obs.obstacles) == 1 and isinstance(obs.obstacles[0], Cuboid)
    assert obs.index == "oriented_vmi"
    assert np.all(obs.obstacles[0].distance(load_backbone(obs)) > 0)  # free at the start
    load = load_scenario(TASKS / "load.toml")
    np.testing.assert_array_equal(load.wrench, [0, 0, -0.25, 0, 0, 0])
    assert load.index == "oriented_cmi" and load.index_sense == "min"
    steps = np.diff(np.vstack([load.tip0, load.trajectory.points]), axis=0)
    assert np.allclose(steps, steps[0])  # a straight line, equal spacing


def load_backbone(scn):
    return scn.robot.solve(scn.q0, scn.wrench).positions


# ------------------------------------------------------------------ parsing and defaults
def test_minimal_file_defaults():
    scn = parse_scenario(minimal(), source="mini.toml", default_name="mini")
    assert scn.name == "mini"
    assert scn.dt == 0.5
    assert scn.robot.name == "paper"
    np.testing.assert_array_equal(scn.wrench, np.zeros(6))
    assert [c.name for c in scn.controllers] == ["rr", "dls", "tsgp"]
    assert scn.index == "vmi_weighted" and scn.index_sense == "max"
    assert scn.obstacles == ()
    np.testing.assert_allclose(scn.q0[0::2], np.deg2rad([0.0, 30.0, -30.0]))
    np.testing.assert_allclose(scn.robot.exposed_lengths(scn.q0), [0.06] * 3)
    # origin = "tip": the line starts at the start tip, 3 equal steps, start excluded
    np.testing.assert_allclose(scn.trajectory.points[-1], scn.tip0 + np.array([0.003, 0, 0]))
    np.testing.assert_allclose(np.diff(scn.trajectory.points, axis=0), [[0.001, 0, 0]] * 2,
                               atol=1e-15)


def test_trajectory_kinds():
    data = with_(minimal(), "trajectory", {"type": "polyline", "origin": "world",
                                           "vertices": [[0, 0, 0.1], [0.01, 0, 0.1],
                                                        [0.01, 0.01, 0.1]],
                                           "points_per_segment": 2, "closed": True})
    t = parse_scenario(data).trajectory
    assert len(t) == 6 and t.corners == (1, 3, 5)
    np.testing.assert_allclose(t.points[1], [0.01, 0, 0.1])
    np.testing.assert_allclose(t.points[-1], [0, 0, 0.1])
    data = with_(minimal(), "trajectory", {"type": "points", "points": [[0, 0, 0.1],
                                                                        [0, 0, 0.11]],
                                           "hold": 2})
    t = parse_scenario(data).trajectory
    assert len(t) == 4
    np.testing.assert_allclose(t.points[-1], [0, 0, 0.11])
    data = with_(minimal(), "trajectory", {"type": "square", "origin": "tip", "side": 0.01,
                                           "first": [0, 0, 1], "second": [1, 0, 0],
                                           "points_per_side": 3})
    scn = parse_scenario(data)
    assert len(scn.trajectory) == 12 and scn.trajectory.corners == (2, 5, 8, 11)
    np.testing.assert_allclose(scn.trajectory.points[2], scn.tip0 + np.array([0, 0, 0.01]))
    twice = parse_scenario(with_(data, "trajectory.repeat", 2)).trajectory
    assert len(twice) == 24 and twice.corners == (2, 5, 8, 11, 14, 17, 20, 23)
    np.testing.assert_array_equal(twice.points[12:], scn.trajectory.points)


def test_circle_trajectory():
    """``type = "circle"``: the start point turned about the axis, ``points`` per turn, back
    to the start at the end of every turn (``repeat``); counter-clockwise about the axis."""
    data = with_(minimal(), "trajectory", {"type": "circle", "origin": "tip",
                                           "center": [0.004, 0, 0.001], "axis": [0, 0, 2],
                                           "points": 8, "repeat": 2})
    scn = parse_scenario(data)
    pts = scn.trajectory.points - scn.tip0
    assert len(pts) == 16 and scn.trajectory.corners == ()
    np.testing.assert_allclose(np.linalg.norm(pts[:, :2] - [0.004, 0], axis=1), 0.004)
    np.testing.assert_allclose(pts[:, 2], 0.0, atol=1e-15)
    np.testing.assert_allclose(pts[[7, 15]], 0.0, atol=1e-15)  # each turn ends at the start
    np.testing.assert_allclose(pts[1], [0.004, -0.004, 0])  # a quarter turn, right-hand rule
    np.testing.assert_allclose(pts[:8], pts[8:], atol=1e-15)


def test_compared_index_defaults_to_the_optimised_one():
    """Without ``[metrics] index`` a file compares the index its objective climbs."""
    cases = [({"type": "manipulability", "kind": "vmi"}, "vmi", "max"),
             ({"type": "manipulability", "kind": "vmi", "weighted": True}, "vmi_weighted",
              "max"),
             ({"type": "manipulability", "kind": "compliance", "gain": -1.0}, "oriented_cmi",
              "min"),
             ({"type": "manipulability", "kind": "cmi"}, "vmi_weighted", "max"),
             ({"type": "elastic_stability"}, "stability", "max")]
    for task, index, sense in cases:
        data = minimal()
        data["load"] = {"force": [0, 0, -0.05]}
        data["tasks"].append({**task, "controllers": ["tsgp"]})
        scn = parse_scenario(data)
        assert (scn.index, scn.index_sense) == (index, sense), task
    data = minimal()
    data["tasks"].append({"type": "manipulability", "kind": "vmi"})
    data["metrics"] = {"index": "vmi_weighted"}  # a given index wins
    assert parse_scenario(data).index == "vmi_weighted"
    assert parse_scenario(minimal()).index == "vmi_weighted"  # no objective at all


def test_own_tubes_and_q_start():
    tube = {"inner_diameter": 0.6e-3, "outer_diameter": 0.8e-3, "straight_length": 0.2,
            "curved_length": 0.05, "curvature": 15.0, "youngs_modulus": 60e9,
            "shear_modulus": 23.1e9, "gamma_min": 0.01, "gamma_max": 0.15}
    data = minimal()
    data["robot"] = {"tubes": [tube], "name": "single", "max_step": 0.004}
    data["start"] = {"q": [0.1, -0.15]}
    scn = parse_scenario(data)
    assert scn.robot.n == 1 and scn.robot.name == "single"
    assert scn.robot.max_step == 0.004
    np.testing.assert_allclose(scn.q0, [0.1, -0.15])


def test_obstacles_load_metrics_and_controller_options():
    data = minimal()
    data["obstacles"] = [{"type": "cuboid", "origin": "tip", "center": [0.02, 0, 0],
                          "size": [0.01, 0.004, 0.006], "spacing": 0.001},
                         {"type": "points", "points": [[0, 0.05, 0.1]]}]
    data["load"] = {"force": [0, 0, -0.1]}
    data["metrics"] = {"index": "oriented_vmi"}
    data["controllers"] = [{"type": "rr"}, {"type": "dls", "damping": 0.01},
                           {"type": "qp", "name": "qp-default"}]
    data["tasks"].append({"type": "manipulability", "kind": "vmi", "gain": 2.0,
                          "controllers": ["qp-default"]})
    scn = parse_scenario(data)
    box, cloud = scn.obstacles
    assert isinstance(box, Cuboid) and isinstance(cloud, PointCloud)
    np.testing.assert_allclose(box.center, scn.tip0 + np.array([0.02, 0, 0]))
    assert scn.obstacle_cloud.shape == (len(box.points) + 1, 3)
    assert scn.index_sense == "max"
    np.testing.assert_array_equal(scn.wrench, [0, 0, -0.1, 0, 0, 0])
    assert scn.controller("dls").options == {"damping": 0.01}
    assert scn.controller("dls").make().damping == 0.01
    assert [type(t).__name__ for t in scn.build_stack("rr")] == ["TipPosition", "JointLimits"]
    assert [type(t).__name__ for t in scn.build_stack("qp-default")][-1] == "Manipulability"
    # fresh task objects for every stack
    assert scn.build_stack("rr")[0] is not scn.build_stack("rr")[0]
    # a spec that is not listed still works (e.g. another QP backend)
    assert scn.controller("tsgp").kind == "tsgp"


def test_paper_forms_from_a_task_file():
    """``limits = false`` in a controller entry gives the paper's exact RR / TSGP; the
    default entries are the limit-safe forms."""
    data = minimal()
    data["controllers"] = [{"type": "rr"}, {"type": "rr", "name": "paper-rr", "limits": False},
                           {"type": "tsgp"},
                           {"type": "tsgp", "name": "paper-tsgp", "limits": False}]
    scn = parse_scenario(data)
    assert scn.controller("rr").make().limits is True
    assert scn.controller("paper-rr").make().limits is False
    tsgp, paper = scn.controller("tsgp").make(), scn.controller("paper-tsgp").make()
    assert tsgp.limits and tsgp.step_check is not None
    assert not paper.limits and paper.step_check is None


def test_obstacle_task_gets_the_cloud_and_body_vmi_refers_to_it():
    data = minimal()
    data["obstacles"] = [{"type": "cuboid", "center": [0.0, 0.05, 0.1],
                          "size": [0.01, 0.01, 0.01]}]
    data["tasks"] += [{"type": "obstacle_avoidance", "threshold": 0.004, "speed": 0.002},
                      {"type": "manipulability", "kind": "body_vmi", "obstacle": "obstacle",
                       "controllers": ["tsgp"]}]
    scn = parse_scenario(data)
    stack = scn.build_stack("tsgp")
    avoid, body = stack[2], stack[3]
    np.testing.assert_array_equal(avoid.obstacles, scn.obstacles[0].points)
    assert body.obstacle is avoid


def test_task_types_cover_the_task_classes():
    types = task_types()
    for name in ("tip_position", "joint_limits", "manipulability", "obstacle_avoidance",
                 "body_velocity", "velocity_limits"):
        assert name in types


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize("path, value, words", [
    ("colour", "red", ["colour", "unknown key"]),
    ("dt", -0.5, ["dt", "> 0"]),
    ("dt", "fast", ["dt", "number"]),
    ("start.gamma", [0.06, 0.06], ["start.gamma", "3 entries"]),
    ("start.gamma", [0.06, 0.06, 0.5], ["start", "gamma"]),
    ("start.alpha", [0, 0, 0], ["alpha_deg", "not both"]),
    ("start.beta", [0, 0, 0], ["start.beta", "unknown key"]),
    ("robot", {"preset": "dual"}, ["robot.preset", "dual"]),
    ("trajectory.type", "spiral", ["trajectory.type", "spiral"]),
    ("trajectory", {"type": "circle", "center": [0, 0, 0.01], "axis": [0, 0, 1],
                    "points": 10}, ["trajectory.start", "axis"]),
    ("trajectory", {"type": "circle", "center": [0.01, 0, 0], "axis": [0, 0, 0],
                    "points": 10}, ["trajectory.axis"]),
    ("trajectory", {"type": "circle", "center": [0.01, 0, 0], "axis": [0, 0, 1],
                    "points": 2}, ["trajectory.points", ">= 3"]),
    ("trajectory.points", 0, ["trajectory.points", ">= 1"]),
    ("trajectory.points", 2.5, ["trajectory.points", "integer"]),
    ("trajectory.origin", "base", ["trajectory.origin", "tip"]),
    ("trajectory.end", [0, 0, "x"], ["trajectory.end", "numbers"]),
    ("trajectory.speed", 0.1, ["trajectory.speed", "unknown key"]),
    ("load.force", [0, 0], ["load.force", "3 entries"]),
    ("load.torque", [0, 0, 0], ["load.torque", "unknown key"]),
    ("tasks.0.gain", 2.0, ["tasks[0]", "gain"]),
    ("tasks.0.target", [0, 0, 0], ["tasks[0].target", "set by the scenario"]),
    ("tasks.1.stiffness", 1.0, ["tasks[1].stiffness", "unknown option"]),
    ("tasks.1.type", "joint_limit", ["tasks[1].type", "joint_limit"]),
    ("tasks.1.controllers", ["lqr"], ["tasks[1].controllers", "lqr"]),
    ("metrics.index", "speed", ["metrics.index", "speed"]),
    ("metrics.index", "oriented_vmi", ["metrics.index", "obstacles"]),
    ("controllers", [{"type": "lqr"}], ["controllers[0].type", "lqr"]),
    ("controllers", [{"type": "qp:nosuchsolver"}], ["controllers[0]", "nosuchsolver"]),
    ("controllers", [{"type": "dls", "damping": -1}], ["controllers[0]", "damping"]),
    ("controllers", [{"type": "dls", "dampnig": 1}], ["controllers[0]", "dampnig"]),
    ("controllers", [{"type": "rr"}, {"type": "rr"}], ["controllers[1].name", "twice"]),
    ("controllers", [], ["controllers", "no controller"]),
    ("obstacles", [{"type": "cuboid", "center": [0, 0, 0], "size": [0.01, 0, 0.01]}],
     ["obstacles[0].size", "> 0"]),
    ("obstacles", [{"type": "torus"}], ["obstacles[0].type", "torus"]),
    ("obstacles", {"type": "cuboid"}, ["obstacles", "array of tables"]),
])
def test_bad_values_name_file_key_and_reason(path, value, words):
    data = with_(minimal(), path, value)
    msg = error_of(data)
    for w in words:
        assert w in msg, msg


def test_missing_required_parts():
    for key in ("start", "trajectory", "tasks"):
        data = minimal()
        del data[key]
        msg = error_of(data)
        assert key in msg and "missing" in msg
    data = minimal()
    data["tasks"] = [{"type": "joint_limits"}]
    assert "tip_position" in error_of(data)
    data = minimal()
    del data["trajectory"]["end"]
    assert "trajectory.end" in error_of(data)


def test_invalid_task_option_value_is_reported_with_its_task():
    data = with_(minimal(), "tasks.0", {"type": "tip_position", "gain": 3.0})
    msg = error_of(data)
    assert "tasks[0]" in msg and "gain" in msg


def test_malformed_files(tmp_path):
    bad = tmp_path / "broken.toml"
    bad.write_text("name = 'x'\n[start\n")
    with pytest.raises(ScenarioError, match=r"broken\.toml: not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.toml")
    wrong = tmp_path / "wrong.toml"
    wrong.write_text((TASKS / "square.toml").read_text().replace("side = 0.030",
                                                                 "side = -0.030"))
    with pytest.raises(ScenarioError, match=r"wrong.toml: trajectory.side: must be > 0"):
        load_scenario(wrong)


def test_scenario_error_is_a_value_error():
    assert issubclass(ScenarioError, ValueError)
    assert issubclass(ScenarioError, ctrqp.CtrqpError)


# ------------------------------------------------------------------ geometry
def test_cuboid_cloud_and_signed_distance():
    box = Cuboid([0.0, 0.0, 0.1], [0.01, 0.02, 0.004], spacing=0.002)
    P = box.points
    d = np.abs(P - box.center) - 0.5 * box.size
    assert np.allclose(np.max(d, axis=1), 0.0, atol=1e-12)  # every point on the surface
    # spacing respected along each edge direction
    xs = np.unique(np.round(P[:, 0], 9))
    assert np.max(np.diff(xs)) <= 0.002 + 1e-12
    dist = box.distance([[0.0, 0.0, 0.1], [0.0, 0.0, 0.1025], [0.008, 0.0, 0.1],
                         [0.008, 0.013, 0.1]])
    np.testing.assert_allclose(dist, [-0.002, 0.0005, 0.003, math.hypot(0.003, 0.003)])
    cloud = PointCloud([[0, 0, 0], [1, 0, 0]])
    np.testing.assert_allclose(cloud.distance([[0.2, 0, 0], [0.9, 0.1, 0]]),
                               [0.2, math.hypot(0.1, 0.1)])
    with pytest.raises(ValueError):
        Cuboid([0, 0, 0], [0.01, -0.01, 0.01])


STRICT = [
    (("tasks", 1, "hard"), "false", ["tasks[1].hard", "true or false", "'false'"]),
    (("tasks", 0, "gain"), "1.0", ["tasks[0].gain", "must be a number"]),
    (("tasks", 0, "gain"), True, ["tasks[0].gain", "must be a number", "True"]),
    (("tasks", 2, "weighted"), 1, ["tasks[2].weighted", "true or false"]),
    (("tasks", 2, "kind"), "vmii", ["tasks[2].kind", "one of 'vmi'"]),
    (("tasks", 2, "gian"), 1.0, ["tasks[2].gian", "unknown option", "did you mean 'gain'"]),
    (("controllers", 0, "damp"), 0.1, ["controllers[0].damp", "allowed: limits"]),
    (("controllers", 0, "limits"), "no", ["controllers[0].limits", "true or false"]),
    (("dtt",), 0.5, ["dtt: unknown key", "did you mean 'dt'"]),
    (("trajectory", "sied"), 0.5, ["trajectory.sied", "did you mean 'side'"]),
    (("trajectory", "side"), 1.0, ["trajectory: point", "out of reach", "0.5 m"]),
]


@pytest.mark.parametrize(("where", "value", "words"), STRICT,
                         ids=[".".join(map(str, w)) + "=" + repr(v) for w, v, _ in STRICT])
def test_task_files_are_strict(where, value, words):
    import copy
    import tomllib

    data = copy.deepcopy(tomllib.loads((TASKS / "square.toml").read_text()))
    node = data
    for key in where[:-1]:
        node = node[key]
    node[where[-1]] = value
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, source="square.toml")
    msg = str(info.value)
    assert msg.startswith("square.toml: ")
    for w in words:
        assert w in msg, (w, msg)


def test_a_start_inside_an_obstacle_is_named():
    data = minimal()
    scn = parse_scenario(minimal())
    inside = scn.robot.solve(scn.q0).positions[len(scn.robot.solve(scn.q0).s) // 2]
    data["obstacles"] = [{"type": "sphere", "center": inside.tolist(), "radius": 0.002}]
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]: the start configuration's "
                                            r"backbone is inside"):
        parse_scenario(data, source="inside.toml")
