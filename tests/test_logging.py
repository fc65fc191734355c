"""rerun recordings: written headless and read back with rerun-sdk's own reader."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ctrqp.logging import (
    DEFAULT_ELLIPSOID_SCALE,
    entity_name,
    read_rrd,
    record,
    scalar_series,
    velocity_ellipsoid,
)
from ctrqp.simulation import Cuboid, SimulationResult

rerun = pytest.importorskip("rerun")


def synthetic(controller: str = "tsgp", steps: int = 7, *, obstacles: bool = True,
              seed: int = 0) -> SimulationResult:
    """A hand-made result with known numbers (no mechanics involved)."""
    rng = np.random.default_rng(seed)
    k = np.arange(steps, dtype=float)
    res = SimulationResult(controller=controller, scenario="synthetic", dt=0.5,
                           q0=np.zeros(6), tip0=np.array([0.0, 0.0, 0.1]),
                           steps_planned=steps, has_obstacles=obstacles,
                           corners=(3,))
    res.q = rng.normal(size=(steps, 6)) * 0.01
    res.qdot = rng.normal(size=(steps, 6)) * 0.02
    res.tip = np.column_stack([0.001 * k, 0.002 * k, 0.1 + 0 * k])
    res.target = res.tip + 1e-4
    res.position_error = np.linalg.norm(res.tip - res.target, axis=1) * (1 + k)
    res.vmi = 0.01 + 0.001 * k
    res.vmi_weighted = 0.005 + 0.001 * k
    res.oriented_vmi = (0.02 - 0.001 * k) if obstacles else np.full(steps, np.nan)
    res.oriented_cmi = 0.03 + 0 * k
    res.obstacle_distance = (0.004 - 0.0005 * k) if obstacles else np.full(steps, np.nan)
    res.closest_point = (res.tip * 0.5) if obstacles else np.full((steps, 3), np.nan)
    res.closest_arc_length = np.full(steps, 0.05)
    res.n_active = np.array([3 + (j % 2) for j in range(steps)])
    res.active = [["tip:x", "tip:y", "tip:z"]] * steps
    res.solve_time = 1e-4 * (1 + k)
    res.step_time = 1e-3 * (1 + k)
    res.alpha = np.full(steps, 0.5)
    res.residual = np.zeros(steps)
    res.guard = np.where(k == 2, 0.5, 1.0)
    res.stability = 0.2 - 0.05 * k
    res.stability_index = (res.stability < 0).astype(int)
    res.snap = np.diff(np.r_[0, res.stability_index]) != 0
    res.backbones = [np.column_stack([np.zeros(5), 0.001 * j * np.ones(5),
                                      np.linspace(0, 0.1, 5)]) for j in range(steps)]
    res.tip_jacobian = rng.normal(size=(steps, 3, 6)) * 0.05
    return res


def test_entity_names():
    assert entity_name("tsgp") == "tsgp"
    assert entity_name("qp:osqp") == "qp_osqp"
    assert entity_name("my dls/2") == "my_dls_2"


def test_velocity_ellipsoid_is_the_svd_of_jp():
    rng = np.random.default_rng(1)
    Jp = rng.normal(size=(3, 6))
    half, quat = velocity_ellipsoid(Jp, scale=1.0)
    R = Rotation.from_quat(quat).as_matrix()
    # the ellipsoid {Jp x : |x| <= 1} has shape matrix Jp Jp^T = R diag(half^2) R^T
    np.testing.assert_allclose(R @ np.diag(half**2) @ R.T, Jp @ Jp.T, atol=1e-12)
    np.testing.assert_allclose(half, np.linalg.svd(Jp, compute_uv=False))
    assert np.linalg.det(R) == pytest.approx(1.0)
    half2, _ = velocity_ellipsoid(Jp, scale=0.02)
    np.testing.assert_allclose(half2, 0.02 * half)


def test_record_and_read_back(tmp_path):
    a = synthetic("tsgp", seed=0)
    b = synthetic("qp:osqp", seed=1)
    box = Cuboid([0.01, 0.0, 0.05], [0.004, 0.004, 0.004], spacing=0.001)
    path = record({"tsgp": a, "qp:osqp": b}, tmp_path / "sub" / "run.rrd", obstacles=[box])
    assert path.exists() and path.stat().st_size > 0
    data = read_rrd(path)
    for prefix in ("tsgp", "qp_osqp"):
        for ent in ("world/backbone", "world/tip", "world/tip_path", "world/target",
                    "world/velocity_ellipsoid", "world/closest_point",
                    "metrics/position_error", "metrics/vmi", "metrics/vmi_weighted",
                    "metrics/oriented_vmi", "metrics/oriented_cmi",
                    "metrics/obstacle_distance", "joints/velocity", "joints/position",
                    "solver/time", "solver/active", "solver/guard"):
            entry = data[f"/{prefix}/{ent}"]
            assert entry["step"] == list(range(7)), ent
        # static parts
        assert "Points3D:positions" in data[f"/{prefix}/world/obstacles"]["static"]
        assert "LineStrips3D:strips" in data[f"/{prefix}/world/target_path"]["static"]
        assert "ViewCoordinates:xyz" in data[f"/{prefix}/world"]["static"]
    # values: scalars are float64, exact
    for prefix, res in (("tsgp", a), ("qp_osqp", b)):
        for name in ("position_error", "vmi", "vmi_weighted", "oriented_vmi", "oriented_cmi",
                     "obstacle_distance"):
            _, vals = scalar_series(data, f"{prefix}/metrics/{name}")
            np.testing.assert_array_equal(vals[:, 0], getattr(res, name))
        _, qd = scalar_series(data, f"{prefix}/joints/velocity")
        np.testing.assert_array_equal(qd, res.qdot)
        _, q = scalar_series(data, f"{prefix}/joints/position")
        np.testing.assert_array_equal(q, res.q)
        _, t = scalar_series(data, f"{prefix}/solver/time")
        np.testing.assert_array_equal(t[:, 0], res.solve_time)
        _, n = scalar_series(data, f"{prefix}/solver/active")
        np.testing.assert_array_equal(n[:, 0], res.n_active)
        _, g = scalar_series(data, f"{prefix}/solver/guard")
        np.testing.assert_array_equal(g[:, 0], res.guard)
    names = data["/tsgp/joints/velocity"]["static"]["SeriesLines:names"]
    assert names == ["alpha_1", "beta_1", "alpha_2", "beta_2", "alpha_3", "beta_3"]
    # geometry: float32 in the file
    ent = data["/tsgp/world/backbone"]
    for k in range(7):
        (strip,) = ent["LineStrips3D:strips"][k]
        np.testing.assert_allclose(np.array(strip), a.backbones[k], atol=1e-7)
    tips = np.array([p[0] for p in data["/tsgp/world/tip"]["Points3D:positions"]])
    np.testing.assert_allclose(tips, a.tip, atol=1e-7)
    targets = np.array([p[0] for p in data["/tsgp/world/target"]["Points3D:positions"]])
    np.testing.assert_allclose(targets, a.target, atol=1e-7)
    (path_strip,) = data["/tsgp/world/tip_path"]["LineStrips3D:strips"][-1]
    np.testing.assert_allclose(np.array(path_strip), a.tip, atol=1e-7)
    (tp,) = data["/tsgp/world/target_path"]["static"]["LineStrips3D:strips"]
    np.testing.assert_allclose(np.array(tp), a.target, atol=1e-7)
    cloud = np.array(data["/tsgp/world/obstacles"]["static"]["Points3D:positions"])
    np.testing.assert_allclose(cloud, box.points, atol=1e-7)
    ell = data["/qp_osqp/world/velocity_ellipsoid"]
    for k in range(7):
        half, quat = velocity_ellipsoid(b.tip_jacobian[k], DEFAULT_ELLIPSOID_SCALE)
        np.testing.assert_allclose(ell["Ellipsoids3D:half_sizes"][k][0], half, rtol=1e-6)
        np.testing.assert_allclose(ell["Ellipsoids3D:centers"][k][0], b.tip[k], atol=1e-7)
        q = np.array(ell["Ellipsoids3D:quaternions"][k][0])
        np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(),
                                   Rotation.from_quat(quat).as_matrix(), atol=1e-6)


def test_undefined_series_are_not_logged(tmp_path):
    res = synthetic("rr", obstacles=False)
    data = read_rrd(record(res, tmp_path / "free.rrd"))
    assert "/rr/metrics/oriented_vmi" not in data
    assert "/rr/metrics/obstacle_distance" not in data
    assert "/rr/world/closest_point" not in data
    assert "/rr/world/obstacles" not in data
    assert data["/rr/metrics/vmi"]["step"] == list(range(7))


def test_partial_run_is_recorded(tmp_path):
    res = synthetic("dls", steps=4)
    res.steps_planned = 10
    res.error = "dls: step 4 of 10 failed: test"
    data = read_rrd(record([res], tmp_path / "partial.rrd"))
    assert data["/dls/metrics/position_error"]["step"] == [0, 1, 2, 3]


def test_read_rrd_can_select_entities(tmp_path):
    data = read_rrd(record(synthetic(), tmp_path / "x.rrd"),
                    entities=["tsgp/metrics/vmi"])
    assert list(data) == ["/tsgp/metrics/vmi"]


def _rerun_cli():
    here = Path(sys.executable).parent / "rerun"
    return str(here) if here.exists() else shutil.which("rerun")


@pytest.mark.skipif(_rerun_cli() is None, reason="rerun CLI not found")
def test_rerun_cli_verifies_the_file(tmp_path):
    path = record(synthetic(), tmp_path / "v.rrd")
    out = subprocess.run([_rerun_cli(), "rrd", "verify", str(path)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr


def test_the_recording_carries_a_default_layout(tmp_path):
    """Opening the file shows a ready layout: an overlay tab, then one tab per controller
    with its 3D view and the time series of errors, indices and joint velocities."""
    from ctrqp.blueprint import read_blueprint
    from ctrqp.logging import read_rrd, record

    cloud = np.random.default_rng(1).normal(size=(20, 3)) * 1e-3
    runs = {"rr": synthetic("rr"), "qp:osqp": synthetic("qp:osqp", seed=1)}
    path = record(runs, tmp_path / "two.rrd", obstacles=cloud)
    views = read_blueprint(path)
    tabs = list(dict.fromkeys(v.tab for v in views))
    assert tabs == ["all controllers", "rr", "qp_osqp"]
    overlay = [v for v in views if v.tab == "all controllers"]
    assert [v.kind for v in overlay] == ["3D", "time series", "time series"]
    assert set(overlay[0].contents) == {"/rr/world/**", "/qp_osqp/world/**"}
    for c in ("rr", "qp_osqp"):
        mine = {v.name: v for v in views if v.tab == c}
        assert set(mine) == {f"{c}: 3D", f"{c}: position error and clearance (m)",
                             f"{c}: indices", f"{c}: joint velocities (rad/s, m/s)"}
        assert mine[f"{c}: 3D"].kind == "3D" and mine[f"{c}: 3D"].origin == f"/{c}/world"
        assert mine[f"{c}: joint velocities (rad/s, m/s)"].origin == f"/{c}/joints/velocity"
    # every entity a view points at exists in the recording
    data = read_rrd(path)
    for v in views:
        for query in v.contents:
            if query.startswith("/") and not query.endswith("**"):
                assert query in data, query
        if v.origin != "/":
            assert any(e.startswith(v.origin) for e in data), v.origin
    single = read_blueprint(record({"tsgp": synthetic(obstacles=False)}, tmp_path / "1.rrd"))
    assert {v.tab for v in single} == {"tsgp"} and len(single) == 4
    assert "tsgp: position error (m)" in {v.name for v in single}


def test_a_file_without_a_layout_is_named(tmp_path):
    import rerun as rr

    from ctrqp.blueprint import read_blueprint

    rec = rr.RecordingStream("bare")
    rec.save(str(tmp_path / "bare.rrd"))
    rec.log("x", rr.Scalars(1.0))
    rec.flush()
    rec.disconnect()
    with pytest.raises(ValueError, match="no blueprint"):
        read_blueprint(tmp_path / "bare.rrd")
