"""Twisted unloaded equilibria from the reduced problem (:mod:`ctrqp.mechanics.unloaded`):
its tip frames against the full model's solve, its Jacobi test against the full test, on
stable and unstable rows of three robots."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ctrqp.errors import ConfigurationError
from ctrqp.mechanics import core, torsion
from ctrqp.mechanics.conjugate import MAX_PHASE_STEP, jacobi_count
from ctrqp.mechanics.stages import MAX_ITER, TOLERANCE
from ctrqp.mechanics.unloaded import reduced_count, twisted_rows
from ctrqp.robot import preset


def _twisted_rows(robot, count, seed):
    rng = np.random.default_rng(seed)
    tp = robot.tube_table
    rows = []
    while len(rows) < count:
        q = robot.random_q(rng)
        if torsion.twisted(core.layout(tp, q)[3]):
            rows.append(q)
    return np.array(rows)


@pytest.mark.parametrize("name, count", [("paper", 400), ("two_tube", 150),
                                         ("four_tube", 150)])
def test_reduced_test_counts_as_the_full_test(name, count):
    """The reduced index (conjugate points, negative tip eigenvalues) equals the full
    model's on every row where the reduced Newton converges, unstable rows included."""
    robot = preset(name)
    tp, w = robot.tube_table, np.zeros(6)
    unstable = compared = 0
    for q in _twisted_rows(robot, count, 3):
        uz, ok = torsion.solve(tp, q, robot.max_step, TOLERANCE, MAX_ITER, 20)[:2]
        if not ok:
            continue
        nodes = torsion.integrate(tp, q, uz, robot.max_step, True, False)[2]
        conjugate, negative = reduced_count(tp, q, nodes, MAX_PHASE_STEP)
        full = jacobi_count(tp, q, w, np.r_[uz, 0.0, 0.0], robot.max_step, 0, MAX_PHASE_STEP)
        assert conjugate >= 0
        assert (conjugate, negative) == (full[0], full[1])
        compared += 1
        unstable += full[0] + full[1] > 0
    assert compared >= 0.9 * count
    if name == "paper":
        assert unstable >= 3  # the set has unstable equilibria to tell apart


def test_recording_leaves_the_residual_as_it_is(robot):
    tp = robot.tube_table
    q = _twisted_rows(robot, 1, 5)[0]
    uz = np.array([0.4, -0.9, 1.7])
    b, B = torsion.residual(tp, q, uz, robot.max_step)
    x, frame, nodes = torsion.integrate(tp, q, uz, robot.max_step, True, False)
    n = robot.n
    assert np.allclose(x[n - 1:2 * n - 1, 0], b, rtol=0, atol=1e-14)
    assert np.allclose(x[n - 1:2 * n - 1, 1:], B, rtol=0, atol=1e-12)
    assert frame.shape == (12, 1) and nodes.shape[1:] == (2, n, n)
    assert np.allclose(nodes[-1, 1], tp[:, 1, None] * B, rtol=0, atol=1e-16)
    empty = torsion.integrate(tp, q, uz, robot.max_step, False, False)
    assert empty[1].size == 0 and empty[2].size == 0


@pytest.mark.parametrize("name", ["paper", "two_tube", "four_tube"])
def test_values_alone_are_the_same_bits(name):
    """The value-only integration of the line search's short trials
    (:data:`~ctrqp.mechanics.torsion.VALUES_BELOW`) gives the values of the full one, bit for
    bit, also far from a solution."""
    robot = preset(name)
    tp, n = robot.tube_table, robot.n
    rng = np.random.default_rng(2)
    for q in _twisted_rows(robot, 40, 4):
        uz = rng.normal(0.0, 3.0, n)
        full = torsion.integrate(tp, q, uz, robot.max_step, False, False)[0]
        values = torsion.integrate(tp, q, uz, robot.max_step, False, False, False)[0]
        assert values.shape == (2 * n - 1, 1)
        assert np.array_equal(values[:, 0], full[:, 0])


@pytest.mark.parametrize("name", ["paper", "two_tube", "four_tube"])
def test_twisted_rows_are_the_cold_solves(name):
    """Rows within 1e-10 m and 1e-9 of ``robot.solve`` (its stable search included), J and Jp
    within 1e-8 relative of ``robot.kinematics``; untwisted rows are left to the closed form."""
    robot = preset(name)
    rng = np.random.default_rng(11)
    qs = np.array([robot.random_q(rng) for _ in range(150)])
    tp = robot.tube_table
    twisted = np.array([torsion.twisted(core.layout(tp, q)[3]) for q in qs])
    done, tips, rotations, J, Jp, residuals = twisted_rows(
        tp, qs, twisted, robot.max_step, TOLERANCE, MAX_ITER, 20, MAX_PHASE_STEP, 8, True)
    frames = twisted_rows(tp, qs, twisted, robot.max_step, TOLERANCE, MAX_ITER, 20,
                          MAX_PHASE_STEP, 8, False)
    assert np.array_equal(frames[0], done) and frames[3].size == 0
    assert np.allclose(frames[1], tips, rtol=0, atol=1e-10)  # helices against the tableau
    assert not np.any(done & ~twisted) and done.sum() >= 0.8 * twisted.sum()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in np.flatnonzero(done):
            kin = robot.kinematics(qs[i])
            shape = kin.shape
            assert shape.stable
            assert np.max(np.abs(tips[i] - shape.tip_position)) <= 1e-10
            assert np.max(np.abs(rotations[i] - shape.rotations[-1])) <= 1e-9
            assert residuals[i] <= TOLERANCE
            assert np.max(np.abs(J[i] - kin.J)) <= 1e-8 * np.max(np.abs(kin.J))
            assert np.max(np.abs(Jp[i] - kin.Jp)) <= 1e-8 * np.max(np.abs(kin.Jp))


def test_jacobian_maps_at_coincident_breakpoints():
    """Tube 2's curved section starting where tube 3 ends (segments of zero or round-off
    length): every row of a J map within 1e-8 relative of ``robot.kinematics`` (a twisted row
    with a zero-length segment goes to the full model)."""
    import ctrqp.batch as cb

    robot = preset("paper")
    tp = robot.tube_table
    rng = np.random.default_rng(5)
    qs = []
    while len(qs) < 30:
        q = robot.random_q(rng)
        q[3] = q[5] + tp[2, 4] - tp[1, 3]  # beta_2 + l_s,2 = beta_3 + l_3
        try:
            robot.check_q(q, strict=True)
        except ConfigurationError:
            continue
        qs.append(q)
    qs = np.array(qs)
    assert min(np.min(core.layout(tp, q)[4]) for q in qs) == 0.0
    out = cb.evaluate(robot, qs, None, ("tip", "J"), engine="serial", progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i, q in enumerate(qs):
            kin = robot.kinematics(q)
            assert np.max(np.abs(out["J"][i] - kin.J)) <= 1e-8 * np.max(np.abs(kin.J))
