"""Flop counting (``ctrqp.bench.counting``) against hand counts of the kernels' source, its
replay against the compiled kernels, and ``ctrqp bench flops``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ctrqp.bench import counting
from ctrqp.bench.flops import OPERATIONS, bench_flops
from ctrqp.derivatives import kinematics_at
from ctrqp.mechanics import core, fused, jets
from ctrqp.mechanics.state import length_row, state_size
from ctrqp.robot import paper_robot


def test_counted_arithmetic_tallies_each_operation():
    with counting.counting():
        a = counting.Counted(1.5)
        b = np.float64(2.0) * a + 1 - a / 3 - 2.0**0.5  # 5 on Counted; 2.0**0.5 is a float
        c = -abs(b) < a  # free
        d = a * np.array([1.0, 2.0])  # 2
        counts = counting.tally()
    assert isinstance(b, counting.Counted) and float(b) == 2.0 * 1.5 + 1 - 1.5 / 3 - 2.0**0.5
    assert c and list(d) == [1.5, 3.0]
    assert counts["flop"] == 7


def test_numpy_functions_that_are_not_counted_are_refused():
    with counting.counting(), pytest.raises(NotImplementedError, match=r"numpy\.sqrt"):
        core.np.sqrt(counting.Counted(2.0))


def _jets(rows: int, cols: int, seed: int = 0):
    return counting.counted_array(np.random.default_rng(seed).standard_normal((rows, cols)))


@pytest.mark.parametrize("M, R", [(5, 0), (6, 6), (12, 6)])
def test_jet_product_count_matches_its_source(M, R):
    """``jmul``: 3 flops per column (``a0 T[b] + T[a] b0``), 1 for the value, then ``jquad``:
    2 per first-order direction of the first ``R`` and 4 per pair."""
    P = jets.pair_count(M, R)
    NC = 1 + M + P
    T = _jets(3, NC)
    expected = T.astype(float).copy()
    jets.jmul(expected, 2, 0, 1, M, R)
    kernel = jets.jmul.py_func
    with counting.counting():
        kernel(T, 2, 0, 1, M, R)
        counts = counting.tally()
    assert counts["flop"] == 3 * NC + 1 + 2 * R + 4 * P
    np.testing.assert_array_equal(T.astype(float), expected)


def test_value_right_hand_side_count_matches_a_hand_count():
    """``fused.rhs_values`` on a segment where all three tubes are present and curved, counted
    by reading its source: 1 / sum E I (3 + 1), u_1xy (2 + 3 + 2 x 6), m_z (6), u_iz' (4 + 2 x 7),
    theta_i' (2 x 2), L u (3), the three rows of R' with p' and R^T F (3 x 14), m_xy' (2 x 5):
    104 flops and two sin, two cos."""
    n = 3
    tp = counting.counted_array(paper_robot().tube_table)
    lj = length_row(n)
    y = lj + 1
    d = y + state_size(n)
    wk = d + state_size(n)
    T = _jets(wk + 8 + 3 * n, 1, seed=1)
    present = np.ones((1, n), np.bool_)
    curved = np.ones((1, n), np.bool_)
    kernel = fused.rhs_values.py_func
    with counting.counting():
        kernel(T, y, d, 0, tp, present, curved, wk)
        counts = counting.tally()
    assert counts == {"flop": 104, "special": 4, "rhs": 0}


@pytest.fixture(scope="module")
def hessian_calls():
    robot = paper_robot()
    q = robot.q_from([0.3, 2.0, -1.0], [0.0251, 0.0203, 0.0752])
    w = np.array([0.05, -0.1, -0.2, 0.0, 0.0, 0.0])
    previous = robot.solve(q - 1e-3, w)

    def hessian_set():
        return kinematics_at(robot.solve(q, w, guess=previous), hessians=True)

    hessian_set()  # compiled before recording
    return counting.record(hessian_set)


def test_record_lists_the_passes_of_a_hessian_set(hessian_calls):
    calls = hessian_calls
    names = [c.name for c in calls]
    assert names.count("ctrqp.mechanics.core.evaluate_nodes") == 2
    orders = [c.args[5] for c in calls if c.name.endswith("evaluate_nodes")]
    assert orders == [0, 6]  # first order, then second order for the pairs of 6 directions
    assert "ctrqp.derivatives.second_pass" in names


def test_replay_agrees_with_the_compiled_pass_and_counts_its_evaluations(hessian_calls):
    calls = hessian_calls
    first = next(c for c in calls if c.name.endswith("evaluate_nodes"))
    counts = counting.count(first)  # raises ReplayMismatch otherwise
    evals = first.kernel(*first.fresh_args())[4]
    assert counts["rhs"] == evals > 0
    assert counts["flop"] > 1000 * evals  # 17 directions of jets: thousands of flops each


def test_a_replay_that_differs_is_reported(hessian_calls, monkeypatch):
    calls = hessian_calls
    first = next(c for c in calls if c.name.endswith("first_pass"))
    real = first.kernel.py_func

    def spoiled(*args):
        out = real(*args)
        out[0][0, 0] += 1.0
        return out

    monkeypatch.setattr(first.kernel, "py_func", spoiled)
    with pytest.raises(counting.ReplayMismatch, match="first_pass"):
        counting.count(first)


def test_bench_flops_reports_each_pass_and_operation(tmp_path):
    path = tmp_path / "flops.json"
    result = bench_flops(samples=1, json_path=str(path), quiet=True)
    assert result["solved"] == 1
    assert set(result["operations"]) == set(OPERATIONS)
    ops = result["operations"]
    assert 0 < ops["warm FK"]["mflop"]["median"] < ops["FK + J + C"]["mflop"]["median"] \
        < ops["Hessian set"]["mflop"]["median"]
    second = [k for k in result["passes"] if k.startswith("integration, second order")]
    assert second and all(result["passes"][k]["gflops"] > 0 for k in second)
    assert json.loads(path.read_text())["passes"].keys() == result["passes"].keys()


def test_iterations_replay_with_the_same_counts_on_another_robot():
    """The chord iterations of a warm four-tube solve: their Broyden updates go through BLAS,
    whose order of summation the replay does not share; the iterations and evaluations are
    the same and the floats agree to ``REPLAY_RTOL``."""
    from ctrqp.robot import four_tube_robot

    robot = four_tube_robot()
    rng = np.random.default_rng(3)
    q = robot.random_q(rng)
    w = np.array([0.02, 0.05, -0.1, 0.0, 0.0, 0.0])
    previous = robot.solve(q, w)

    def warm():
        return robot.solve(q + 1e-3, w, guess=previous)

    warm()
    chord = [c for c in counting.record(warm) if c.name.endswith("core.chord")]
    assert chord
    counts = counting.count(chord[0])
    evals = chord[0].kernel(*chord[0].fresh_args())[4]
    assert counts["rhs"] == evals > 0
