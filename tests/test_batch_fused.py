"""The fused cold rows of a batch (:mod:`ctrqp.mechanics.sweep`): the same bits as a cold
solve of each row, the rows it leaves solved row by row, bad rows marked."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import ctrqp
import ctrqp.batch as cb
from ctrqp import manipulability as mi
from ctrqp.batch import status as st
from ctrqp.mechanics.shooting import solve_shape, stable_search
from ctrqp.mechanics.sweep import cold_shapes


@pytest.fixture(scope="module")
def qs(robot):
    rng = np.random.default_rng(41)
    return np.array([robot.random_q(rng) for _ in range(120)])


def _cold(robot, q):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ctrqp.CtrqpWarning)
        return solve_shape(robot, q, check_stability=False)


@pytest.mark.parametrize("first", [False, True], ids=["solve", "with-first-pass"])
def test_swept_rows_are_the_cold_solves_bit_for_bit(robot, qs, first):
    from ctrqp.derivatives import kinematics_at

    todo = np.ones(len(qs), dtype=bool)
    todo[3] = False
    shapes = cold_shapes(robot, qs, todo, first=first)
    kept = [s for s in shapes if s is not None and s.first_pass is not None]
    assert (len(kept) > 0.8 * len(qs)) if first else not kept
    for shape in kept[:10]:  # the kept first pass gives the kinematics' own bits
        cold = _cold(robot, shape.q)
        ref = kinematics_at(cold, hessians=True)
        assert not shape.keeps_tangent
        kin = kinematics_at(shape, hessians=True)
        for name in ("J", "C", "dJ", "dC", "dyu_dx"):
            assert np.array_equal(getattr(kin, name), getattr(ref, name)), name
        assert kin.rhs_evaluations == ref.rhs_evaluations
        assert shape.keeps_tangent and cold.keeps_tangent  # and the same tangent
        np.testing.assert_array_equal(shape.warm_matrix, cold.warm_matrix)
        np.testing.assert_array_equal(shape.predicted_y_u0(shape.q + 1e-3, np.zeros(6)),
                                      cold.predicted_y_u0(shape.q + 1e-3, np.zeros(6)))
    assert shapes[3] is None
    left = unstable = 0
    for i, (q, shape) in enumerate(zip(qs, shapes, strict=True)):
        ref = _cold(robot, q)
        if shape is None:  # Newton from the torsion start failed
            left += 1
            assert ref.method != "newton" or i == 3
            continue
        if not shape.stable:  # the first equilibrium; stage 8 goes on from it
            unstable += 1
            found = stable_search(robot, q, None, shape)
            assert np.array_equal(found.y_u0, ref.y_u0) and found.method == ref.method
            ref = solve_shape(robot, q, check_stability=False, prefer_stable=False)
        assert ref.method == shape.method == "newton"
        for name in ("positions", "rotations", "torsion", "moment", "y_u0", "chord_matrix"):
            assert np.array_equal(getattr(shape, name), getattr(ref, name)), name
        assert (shape.residual, shape.iterations, shape.rhs_evaluations) == (
            ref.residual, ref.iterations, ref.rhs_evaluations)
        assert shape.jacobi_test == ref.jacobi_test
    assert left + unstable < len(qs) // 4 and unstable > 0  # the set has unstable rows


def test_unloaded_maps_equal_cold_solves_and_kinematics(robot, qs):
    out = cb.evaluate(robot, qs, None, ("tip", "J", "vmi", "stability"), engine="serial",
                      progress=False)
    assert np.all(out["converged"])
    for i, q in enumerate(qs):
        shape = _cold(robot, q)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ctrqp.CtrqpWarning)
            kin = robot.kinematics(q)
        assert out["status"][i] == (st.OK if shape.stable else st.UNSTABLE)
        assert np.array_equal(out["tip"][i], shape.tip_position)
        assert out["residual"][i] == shape.residual
        assert out["stability"][i] == shape.stability
        assert np.max(np.abs(out["J"][i] - kin.J)) <= 1e-8 * np.max(np.abs(kin.J))


def test_bad_rows_between_swept_rows_keep_their_status(robot, qs):
    bad = qs[:8].copy()
    bad[2, 0] = np.inf
    bad[5, 1] = 0.02  # beta_1 > 0
    w = np.zeros((8, 6))
    w[6, 2] = -0.05  # a loaded row: solved row by row
    out = cb.evaluate(robot, bad, w, ("tip", "C"), engine="serial", progress=False)
    assert out["status"][2] == st.INVALID and out["status"][5] == st.OUTSIDE
    assert np.all(np.isnan(out["tip"][[2, 5]]))
    for i in (0, 1, 3, 4, 6, 7):
        ref = _cold(robot, bad[i]) if i != 6 else solve_shape(robot, bad[i], w[i],
                                                              check_stability=False)
        assert np.array_equal(out["tip"][i], ref.tip_position)
    frame = cb.evaluate(robot, bad, w, ("tip",), engine="serial", progress=False)
    assert np.array_equal(frame["status"], out["status"])
    assert np.allclose(frame["tip"], out["tip"], rtol=0, atol=1e-10, equal_nan=True)


@pytest.mark.parametrize("names", [("J", "C", "dJ", "dC", "vmi", "tip"), ("dJ", "cmi")],
                         ids=["hessian-set", "jacobian-only"])
def test_second_order_maps_are_the_rows_kinematics_bit_for_bit(robot, qs, names):
    """A map of the second order takes its cold rows' kinematics from the kept first passes in
    one call (``derivatives.tip_sets``): the same bits as ``kinematics_at`` of each row's
    cold solve (``hessians=True``, or ``"J"`` without ``dC``), loaded rows (row by row)
    included."""
    from ctrqp.derivatives import JACOBIAN_ONLY, kinematics_at

    rows = qs[:24]
    w = np.zeros((len(rows), 6))
    w[[4, 11], 2] = -0.05
    out = cb.evaluate(robot, rows, w, names, engine="serial", progress=False)
    hessians = True if "dC" in names else JACOBIAN_ONLY
    kept = cold_shapes(robot, rows, ~np.any(w != 0.0, axis=1), first=True)
    assert sum(s is not None and s.first_pass is not None for s in kept) > len(rows) // 2
    for i, q in enumerate(rows):
        shape = solve_shape(robot, q, w[i], check_stability=False)
        if not shape.stable:
            shape = stable_search(robot, q, w[i], shape)
        kin = kinematics_at(shape, hessians=hessians)
        assert np.array_equal(out["dJ"][i], kin.dJ)
        for name in set(names) & {"J", "C", "dC"}:
            assert np.array_equal(out[name][i], getattr(kin, name)), name
        for name, value in (("vmi", mi.vmi(kin.Jp).value), ("cmi", mi.cmi(kin.Cp[:, :3]).value),
                            ("tip", shape.tip_position)):
            if name in names:
                assert np.array_equal(out[name][i], value), name


def test_frame_maps_take_unloaded_rows_without_the_full_model(robot, qs):
    """A cold tip-frame map: the untwisted unloaded rows in closed form, within 1e-10 m and
    1e-9 of the cold solve and closer to the SciPy reference than it; the twisted ones that
    the reduced problem finds stable within 1e-10 m and 1e-9 of the cold solve; the rest bit
    for bit."""
    from reference import reference_tip

    from ctrqp.mechanics.arcs import untwisted_poses
    from ctrqp.mechanics.conjugate import MAX_PHASE_STEP
    from ctrqp.mechanics.stages import MAX_ITER, TOLERANCE
    from ctrqp.mechanics.unloaded import twisted_rows

    tp, every = robot.tube_table, np.ones(len(qs), bool)
    out = cb.evaluate(robot, qs, None, ("tip", "rotation"), engine="serial", progress=False)
    closed = untwisted_poses(tp, qs, every)[0]
    reduced = twisted_rows(tp, qs, ~closed, robot.max_step, TOLERANCE, MAX_ITER, 20,
                           MAX_PHASE_STEP, 8, False)[0]
    assert 0.25 * len(qs) < closed.sum() < 0.9 * len(qs)
    assert 0.5 * (~closed).sum() < reduced.sum() <= (~closed).sum()
    checked = 0
    for i, q in enumerate(qs):
        ref = _cold(robot, q)
        assert out["status"][i] == (st.OK if ref.stable else st.UNSTABLE)
        if not (closed[i] or reduced[i]):
            assert np.array_equal(out["tip"][i], ref.tip_position)
            assert out["residual"][i] == ref.residual
            continue
        assert ref.stable
        assert out["residual"][i] == 0.0 if closed[i] else out["residual"][i] <= TOLERANCE
        assert np.max(np.abs(out["tip"][i] - ref.tip_position)) <= 1e-10
        assert np.max(np.abs(out["rotation"][i] - ref.rotations[-1])) <= 1e-9
        if closed[i] and checked < 3:  # exact: nearer the tight reference than RK6
            g, _ = reference_tip(robot, q, np.zeros(6), ref.y_u0)
            assert (np.max(np.abs(out["rotation"][i] - g[:3, :3]))
                    <= np.max(np.abs(ref.rotations[-1] - g[:3, :3])) + 1e-12)
            assert np.max(np.abs(out["tip"][i] - g[:3, 3])) <= 1e-11
            checked += 1


def test_jacobian_maps_take_unloaded_rows_without_the_full_model(robot, qs):
    """A cold map of the tip, J and the VMIs: the untwisted unloaded rows in closed form and
    the twisted ones from the reduced problem (J and the indices within 1e-8 relative, the
    tip within 1e-10 m of ``robot.kinematics``), any other row bit for bit."""
    from ctrqp import manipulability as mp
    from ctrqp.derivatives import kinematics_at
    from ctrqp.mechanics.arcs import untwisted_poses
    from ctrqp.mechanics.conjugate import MAX_PHASE_STEP
    from ctrqp.mechanics.stages import MAX_ITER, TOLERANCE
    from ctrqp.mechanics.unloaded import twisted_rows

    rho = np.array([0.0, 1.0, 0.0])
    out = cb.evaluate(robot, qs, None, ("tip", "J", "vmi", "oriented_vmi"),
                      directions={"oriented_vmi": rho}, engine="serial", progress=False)
    tp, every = robot.tube_table, np.ones(len(qs), bool)
    closed = untwisted_poses(tp, qs, every)[0]
    reduced = twisted_rows(tp, qs, ~closed, robot.max_step, TOLERANCE, MAX_ITER, 20,
                           MAX_PHASE_STEP, 8, True)[0]
    assert 0.25 * len(qs) < closed.sum() < 0.9 * len(qs) and reduced.sum() > 10
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ctrqp.CtrqpWarning)
        for i, q in enumerate(qs):
            kin = kinematics_at(_cold(robot, q))
            values = {"vmi": mp.vmi(kin.Jp).value,
                      "oriented_vmi": mp.oriented_vmi(kin.Jp, rho).value}
            if not (closed[i] or reduced[i]):
                assert np.array_equal(out["J"][i], kin.J)
                assert all(out[k][i] == v for k, v in values.items())
                continue
            assert out["status"][i] == st.OK
            assert np.max(np.abs(out["tip"][i] - kin.shape.tip_position)) <= 1e-10
            assert np.max(np.abs(out["J"][i] - kin.J)) <= 1e-8 * np.max(np.abs(kin.J))
            assert all(abs(out[k][i] - v) <= 1e-8 * v for k, v in values.items())


@pytest.mark.parametrize(("wrench", "gamma"), [
    (None, (0.06, 0.05, 0.04)), (None, (0.03, 0.04, 0.08)),
    ([0.02, -0.03, 0.05, 0.0, 0.0, 0.0], (0.06, 0.05, 0.04)),
    ([0.02, -0.03, 0.05, 1e-3, 0.0, 0.0], (0.06, 0.05, 0.04))],
    ids=["unloaded", "unloaded-twisted", "force", "force+moment"])
def test_warm_rows_are_the_row_by_row_warm_starts_bit_for_bit(robot, wrench, gamma):
    """(The unloaded rows of the twisted grid start from the reduced problem's solution.)"""
    from ctrqp.batch.kernel import _solve, evaluate_chunk

    g1, g2, g3 = (np.array([g]) for g in gamma)
    grid = cb.Grid(robot, (np.linspace(-3.0, 3.0, 24), g1, np.array([2.0]), g2,
                           np.linspace(-1.0, 1.0, 2), g3))
    block = grid.block(0, grid.size)
    ws = np.broadcast_to(np.zeros(6) if wrench is None else np.asarray(wrench), (48, 6))
    out = evaluate_chunk(robot, block.qs, ws, ("tip",), chain_starts=block.chain_starts,
                         start="warm")
    prev = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ctrqp.CtrqpWarning)
        for i, q in enumerate(block.qs):
            shape, code = _solve(robot, q, ws[i], None if block.chain_starts[i] else prev,
                                 "warm")
            assert np.array_equal(out["tip"][i], shape.tip_position)
            assert out["residual"][i] == shape.residual
            assert out["status"][i] == (code if code != st.OK or shape.stable else st.UNSTABLE)
            prev = shape


def test_warm_rows_from_a_shape_with_kinematics_start_from_its_tangent(robot):
    """Where the first row's guess carries the kinematics' boundary derivatives, the batch
    starts it from the tangent predictor with the exact ``B_u``, as ``solve_shape`` does."""
    from ctrqp.derivatives import kinematics_at
    from ctrqp.mechanics.sweep import warm_shapes

    w = np.array([0.02, -0.03, 0.05, 0.0, 0.0, 0.0])
    q0 = robot.q_from([0.3, 2.0, -1.0], [0.06, 0.05, 0.04])
    qs = q0 + np.outer(np.arange(1, 5), np.tile([0.02, -4e-4], 3))
    guess = robot.solve(q0, w)
    kinematics_at(guess)
    assert guess.warm_matrix is not guess.chord_matrix
    run = warm_shapes(robot, qs, np.tile(w, (4, 1)), np.zeros(4, bool), guess)
    assert len(run) == 4
    prev = guess
    for q, shape in zip(qs, run, strict=True):
        ref = solve_shape(robot, q, w, guess=prev, fallbacks=False)
        np.testing.assert_array_equal(shape.tip_position, ref.tip_position)
        assert shape.residual == ref.residual and shape.method == ref.method
        prev = ref
    plain = solve_shape(robot, qs[0], w, guess=robot.solve(q0, w), fallbacks=False)
    assert not np.array_equal(plain.y_u0, run[0].y_u0)  # the tangent start made a difference


def test_bench_map_rows_case_times_each_quantity_set():
    from ctrqp.bench.maps import bench_map, table

    data = bench_map(samples=24, hessian_samples=6, parts=("rows", "warm"))
    rows = data["rows"]
    assert rows["codes"] == ["ctrqp"]
    for name, count in (("tip", 24), ("jvmi", 24), ("hessian", 6)):
        assert rows[name]["rows"] == count and rows[name]["ms_per_row"]["ctrqp"] > 0.0
        assert rows[name]["speedup"] == 1.0
    assert "rows     jvmi, 24 rows, one process: ms per row ctrqp" in table(data)
    warm = data["warm"]  # the warm-start grid map
    assert warm["rows"] == 2400 and warm["ms_per_row"]["ctrqp"] > 0.0
    assert "warm     tip and stability, warm starts along grid lines, 2400 rows" in table(data)
    with pytest.raises(ValueError, match="unknown cases"):
        bench_map(parts=("rowz",))


def test_bench_map_scaling_case_lets_its_engines_take_turns():
    from ctrqp.bench.maps import bench_map, table

    data = bench_map(samples=64, workers=2, parts=("scaling",))["scaling"]
    assert data["workers"] == 2 and set(data["seconds"]) == {"1", "2"}
    assert all(t > 0.0 for t in data["seconds"].values())
    assert data["speedup"] == data["seconds"]["1"] / data["seconds"]["2"]
    assert "scaling  tip only, 64 rows: 1 worker(s)" in table({"seed": 0, "cpus": 2,
                                                               "scaling": data})


def test_row_checks_agree_with_check_q(robot):
    """The vectorised row checks give every row the code ``check_q`` gives it, inside,
    outside, on the boundary and with NaN."""
    from ctrqp.batch.inputs import raw_q
    from ctrqp.batch.kernel import _check, _checks

    rng = np.random.default_rng(3)
    inside = np.array([robot.random_q(rng) for _ in range(200)])
    lo, hi = robot.gamma_bounds
    near = []
    for q in inside[:100]:  # exposed lengths pushed onto and just past their bounds
        gamma = robot.exposed_lengths(q)
        i = rng.integers(robot.n)
        gamma[i] = (lo if rng.random() < 0.5 else hi)[i] + rng.choice([-1e-9, 0.0, 1e-13])
        near.append(raw_q(robot, q[0::2], gamma))
    rows = np.vstack([inside, near, inside[:20] + rng.normal(0, 0.02, (20, robot.dof))])
    rows[5, 2] = np.nan
    ws = np.zeros((len(rows), 6))
    ws[7, 1] = np.inf
    codes = _checks(robot, rows, ws)
    assert np.array_equal(codes, [_check(robot, rows[i], ws[i]) for i in range(len(rows))])
    assert {st.OK, st.OUTSIDE, st.INVALID} <= set(codes.tolist())
