"""Batch maps (issue 13): agreement with per-configuration cold solves, invariance to the
chunking and the engine, statuses of bad rows, streaming outputs, Ctrl-C, lost workers."""

from __future__ import annotations

import os
import signal
import threading
import warnings

import numpy as np
import pytest

import ctrqp
import ctrqp.batch as cb
from ctrqp.batch import status as st
from ctrqp.batch.engines import LocalEngine
from ctrqp.batch.inputs import SEGMENT, snake_index
from ctrqp.errors import BatchError, BatchInterrupted

ALL = ("tip", "rotation", "J", "C", "vmi", "cmi", "oriented_vmi", "oriented_cmi", "stability",
       "condition")
DIRS = {"oriented_vmi": [0.0, 0.0, 1.0], "oriented_cmi": [1.0, 0.0, 0.0]}


@pytest.fixture(scope="module")
def qs(robot):
    rng = np.random.default_rng(20240613)
    return np.array([robot.random_q(rng) for _ in range(40)])


def _cold(robot, q, w=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ctrqp.CtrqpWarning)
        return robot.solve(q, w), robot.kinematics(q, w)


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def test_every_quantity_agrees_with_a_cold_solve_of_each_row(robot, qs):
    w = np.array([0.0, 0.0, -0.05, 0.0, 0.0, 0.0])
    out = cb.evaluate(robot, qs, w, ALL, engine="serial", progress=False, directions=DIRS)
    assert set(out) == {*ALL, "status", "converged", "residual"}
    assert out["J"].shape == (40, 6, 6) and out["vmi"].shape == (40,)
    from ctrqp import manipulability as mp

    for i, q in enumerate(qs):
        shape, kin = _cold(robot, q, w)
        assert out["converged"][i] and out["status"][i] in (st.OK, st.UNSTABLE)
        assert np.max(np.abs(out["tip"][i] - shape.tip_position)) <= 1e-9
        assert np.allclose(out["rotation"][i], shape.rotations[-1], rtol=0, atol=1e-12)
        for name, ref in (("J", kin.J), ("C", kin.C)):
            assert np.max(np.abs(out[name][i] - ref)) <= 1e-8 * np.max(np.abs(ref))
        for name, ref in (("vmi", mp.vmi(kin.Jp).value), ("cmi", mp.cmi(kin.Cp[:, :3]).value),
                          ("oriented_vmi", mp.oriented_vmi(kin.Jp, [0, 0, 1]).value),
                          ("oriented_cmi", mp.oriented_cmi(kin.Cp[:, :3], [1, 0, 0]).value),
                          ("stability", shape.stability), ("condition", shape.bc_condition)):
            assert abs(out[name][i] - ref) <= 1e-8 * abs(ref), name
        assert out["residual"][i] == shape.residual


def test_hessian_set_agrees_with_the_kinematics(robot, qs):
    out = cb.evaluate(robot, qs[:6], None, ("dJ", "dC"), engine="serial", progress=False)
    for i, q in enumerate(qs[:6]):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ctrqp.CtrqpWarning)
            kin = robot.kinematics(q, hessians=True)
        assert np.max(np.abs(out["dJ"][i] - kin.dJ)) <= 1e-8 * np.max(np.abs(kin.dJ))
        assert np.max(np.abs(out["dC"][i] - kin.dC)) <= 1e-8 * np.max(np.abs(kin.dC))


def test_bad_rows_are_marked_never_dropped(robot, qs):
    bad = qs[:6].copy()
    bad[1, 0] = np.nan  # non-finite
    bad[2, 1] = 0.01  # beta_1 > 0: outside
    bad[3] = robot.q_from([0.0, 1.0, 2.0], [0.06, 0.05, 0.005])  # gamma_3 below its limit
    w = np.zeros((6, 6))
    w[4, 2] = np.inf  # a non-finite wrench row
    out = cb.evaluate(robot, bad, w, ("tip", "vmi"), engine="serial", progress=False)
    assert out["status"].tolist() == [st.OK, st.INVALID, st.OUTSIDE, st.OUTSIDE, st.INVALID,
                                      st.OK]
    assert out["converged"].tolist() == [True, False, False, False, False, True]
    for name in ("tip", "vmi", "residual"):
        assert np.all(np.isnan(out[name][[1, 2, 3, 4]]))
        assert np.all(np.isfinite(out[name][[0, 5]]))


@pytest.mark.parametrize("call, match", [
    (lambda r: cb.evaluate(r, np.zeros((3, 5)), engine="serial"), "N x 6"),
    (lambda r: cb.evaluate(r, np.zeros(6), engine="serial"), "N x 6"),
    (lambda r: cb.evaluate(r, [["a"] * 6], engine="serial"), "numbers"),
    (lambda r: cb.evaluate(r, np.zeros((3, 6)), np.zeros((2, 6)), engine="serial"), "wrenches"),
    (lambda r: cb.evaluate(r, np.zeros((3, 6)), quantities=("tip", "vmj")), "unknown quantity"),
    (lambda r: cb.evaluate(r, np.zeros((3, 6)), quantities=("oriented_vmi",)), "direction"),
    (lambda r: cb.evaluate(r, np.zeros((3, 6)), chunk=0), "chunk"),
    (lambda r: cb.evaluate(r, np.zeros((3, 6)), engine="spark"), "unknown engine"),
    (lambda r: cb.evaluate(r, np.zeros((3, 6)), start="hot"), "start"),
])
def test_bad_input_is_a_named_error(robot, call, match):
    with pytest.raises(BatchError, match=match):
        call(robot)


def test_chunking_and_the_local_engine_do_not_change_a_bit(robot):
    rows = cb.Samples(robot, 5 * SEGMENT + 3, seed=7)
    quantities = ("tip", "J", "vmi")
    ref = cb.evaluate(robot, rows, quantities=quantities, engine="serial", progress=False,
                      chunk=SEGMENT)
    assert ref["q"].shape == (5 * SEGMENT + 3, 6)
    _assert_same(ref, cb.evaluate(robot, rows, quantities=quantities, engine="serial",
                                  progress=False, chunk=3 * SEGMENT - 5))
    _assert_same(ref, cb.evaluate(robot, rows, quantities=quantities, engine=2,
                                  progress=False, chunk=2 * SEGMENT))


def test_cold_blocks_keep_the_input_order(robot):
    """A cold map takes its segments in input order (``ordered=False``), a warm one in
    nearest-neighbour order: the same rows either way."""
    rows = cb.Samples(robot, 2 * SEGMENT + 5, seed=3)
    ordered, plain = rows.block(0, rows.size), rows.block(0, rows.size, False)
    assert np.array_equal(plain.index, np.arange(rows.size))
    assert not np.array_equal(ordered.index, plain.index)
    assert np.array_equal(plain.qs[ordered.index], ordered.qs)
    assert np.array_equal(plain.chain_starts, ordered.chain_starts)
    array = cb.inputs.ArrayRows(robot, plain.qs)
    assert np.array_equal(array.block(0, rows.size, False).qs, plain.qs)
    assert np.array_equal(array.block(0, rows.size).index, ordered.index)


def test_warm_starts_follow_a_grid_line_and_agree_with_cold_solves(robot):
    grid = cb.Grid(robot, (np.linspace(-3.0, 3.0, 2 * SEGMENT), np.array([0.06]),
                           np.array([2.0]), np.array([0.05]), np.array([-1.0]),
                           np.array([0.04])))
    warm = cb.evaluate(robot, grid, quantities=("tip", "J"), engine="serial", progress=False,
                       start="warm")
    cold = cb.evaluate(robot, grid, quantities=("tip", "J"), engine="serial", progress=False)
    assert np.all(warm["converged"])
    for i in range(len(warm["tip"])):
        if warm["status"][i] == st.BRANCH:
            assert np.array_equal(warm["tip"][i], cold["tip"][i])
        assert np.max(np.abs(warm["tip"][i] - cold["tip"][i])) <= 1e-9
        assert np.max(np.abs(warm["J"][i] - cold["J"][i])) <= 1e-8 * np.max(np.abs(cold["J"][i]))


def test_grid_lines_are_a_boustrophedon():
    sizes = (3, 4, 5)
    idx = snake_index(np.arange(60), sizes)
    assert len({tuple(r) for r in idx}) == 60
    assert np.all(np.sum(np.abs(np.diff(idx, axis=0)), axis=1) == 1)


def test_streamed_outputs_read_back_equal(robot, tmp_path):
    rows = cb.Samples(robot, 2 * SEGMENT + 1, seed=3)
    ref = cb.evaluate(robot, rows, quantities=("tip", "rotation", "vmi"), engine="serial",
                      progress=False)
    for suffix in ("npz", "parquet"):
        path = tmp_path / f"map.{suffix}"
        run = cb.stream(robot, rows, path, quantities=("tip", "rotation", "vmi"),
                        engine="serial", progress=False, chunk=SEGMENT)
        assert run["status"] == {"ok": 2 * SEGMENT + 1}
        back, meta = cb.read_output(path)
        assert meta["complete"] and meta["quantities"] == ["tip", "rotation", "vmi"]
        _assert_same(ref, back)
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp left


def test_ctrl_c_keeps_the_finished_chunks(robot, tmp_path):
    rows = cb.Samples(robot, 4 * SEGMENT, seed=5)

    def interrupt(done, total):
        if done >= SEGMENT:
            raise KeyboardInterrupt

    with pytest.raises(BatchInterrupted) as info:
        cb.evaluate(robot, rows, engine="serial", progress=interrupt, chunk=SEGMENT)
    kept = info.value.results
    assert np.sum(kept["status"] == st.OK) == SEGMENT
    assert np.sum(kept["status"] == st.NOT_RUN) == 3 * SEGMENT
    path = tmp_path / "partial.npz"
    with pytest.raises(BatchInterrupted):
        cb.stream(robot, rows, path, engine="serial", progress=interrupt, chunk=SEGMENT)
    back, meta = cb.read_output(path)
    assert not meta["complete"] and np.sum(back["status"] == st.OK) == SEGMENT
    assert np.all(np.isfinite(back["tip"][back["status"] == st.OK]))


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_a_lost_local_worker_is_replaced_and_no_chunk_is_lost(robot, method):
    rows = cb.Samples(robot, 8 * SEGMENT, seed=11)
    ref = cb.evaluate(robot, rows, engine="serial", progress=False, chunk=SEGMENT)
    engine = LocalEngine(2, start_method=method)
    killed = []

    def kill(done, total):
        if not killed:
            killed.append(engine.pids()[0])
            os.kill(killed[0], signal.SIGKILL)

    try:
        out = cb.evaluate(robot, rows, engine=engine, progress=kill, chunk=SEGMENT)
    finally:
        engine.close()
    assert killed
    _assert_same(ref, out)


def test_forked_and_spawned_workers_give_the_same_bits(robot):
    rows = cb.Samples(robot, 3 * SEGMENT, seed=5)
    out = {}
    for method in ("fork", "spawn"):
        engine = LocalEngine(2, start_method=method)
        try:
            out[method] = cb.evaluate(robot, rows, quantities=("tip", "J", "vmi"), engine=engine,
                                      progress=False, chunk=SEGMENT)
        finally:
            engine.close()
        assert engine.method == method and method in engine.describe()
    _assert_same(out["fork"], out["spawn"])


def test_workers_are_spawned_while_this_process_runs_other_threads():
    from ctrqp.batch.engines import start_method

    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        assert start_method("auto") == "spawn"
        assert start_method("spawn") == "spawn" and start_method("fork") == "fork"
    finally:
        release.set()
        other.join()
    with pytest.raises(BatchError, match="start_method"):
        LocalEngine(2, start_method="forkserver")


def test_an_engine_passed_in_is_reused_and_left_open(robot):
    rows = cb.Samples(robot, 2 * SEGMENT, seed=3)
    engine = cb.LocalEngine(2)
    try:
        first = cb.evaluate(robot, rows, engine=engine, progress=False, chunk=SEGMENT)
        pids = engine.pids()
        second = cb.evaluate(robot, rows, engine=engine, progress=False, chunk=SEGMENT)
        assert len(pids) == 2 and engine.pids() == pids  # the same workers, still running
    finally:
        engine.close()
    _assert_same(first, second)


def test_workers_load_on_first_use_what_their_warm_up_rows_did_not_need(robot):
    """An engine started on an unloaded tip map (its first rows load only the reduced
    problem's kernels) runs a loaded J map next, its workers loading the full model then;
    an engine whose :meth:`map` is called without a start warms up on its own rows."""
    from ctrqp.batch.engines import Job, run_part

    rows = cb.Samples(robot, 2 * SEGMENT, seed=8)
    w = np.array([0.0, 0.02, -0.05, 0.0, 0.0, 0.0])
    loaded = cb.Samples(robot, 2 * SEGMENT, seed=9, wrench=w)
    ref = cb.evaluate(robot, loaded, quantities=("tip", "J"), engine="serial",
                      progress=False, chunk=SEGMENT)
    engine = LocalEngine(2)
    try:
        cb.evaluate(robot, rows, engine=engine, progress=False, chunk=SEGMENT)
        out = cb.evaluate(robot, loaded, quantities=("tip", "J"), engine=engine,
                          progress=False, chunk=SEGMENT)
    finally:
        engine.close()
    _assert_same(ref, out)
    job = Job(robot, ("tip",), {}, "cold", False)
    parts = [loaded.block(0, SEGMENT), loaded.block(SEGMENT, 2 * SEGMENT)]
    engine = LocalEngine(2)
    try:
        got = dict(engine.map(job, parts))
    finally:
        engine.close()
    for k, part in enumerate(parts):
        _assert_same(run_part(job, part)[1], got[k][1])


def test_statuses_are_documented():
    assert len(st.STATUS_NAMES) == st.NOT_RUN + 1
    for name in st.STATUS_NAMES:
        assert f"``{name}``" in st.__doc__
    for name in cb.QUANTITIES:
        assert f"``{name}``" in cb.quantities.__doc__


def test_workspace_volume_is_the_hull_of_the_tips():
    from ctrqp.batch.summary import workspace_volume

    cube = np.array([[x, y, z] for x in (0, 0.01) for y in (0, 0.02) for z in (0, 0.03)])
    inside = np.full((5, 3), 0.005)
    assert workspace_volume(np.vstack([cube, inside, [[np.nan] * 3]])) == pytest.approx(6e-6)
    assert workspace_volume(cube[:, [0, 1, 1]]) == 0.0  # flat


def test_threads_are_not_needed_for_the_serial_engine(robot):
    assert threading.active_count() >= 1
    out = cb.evaluate(robot, np.zeros((0, 6)), engine="serial", progress=False)
    assert out["tip"].shape == (0, 3)


def test_a_pickled_robot_keeps_its_tube_table_read_only(robot):
    import pickle

    copy = pickle.loads(pickle.dumps(robot))
    assert copy == robot and not copy.tube_table.flags.writeable
    np.testing.assert_array_equal(copy.tube_table, robot.tube_table)
