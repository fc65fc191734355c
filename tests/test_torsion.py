"""The unloaded problem reduced to torsion (:mod:`ctrqp.mechanics.torsion`): its Jacobian
against finite differences, its solutions against the full model's Newton."""

from __future__ import annotations

import numpy as np
import pytest

from ctrqp.mechanics import core, torsion
from ctrqp.mechanics.stages import MAX_ITER, TOLERANCE


@pytest.fixture(scope="module")
def samples(robot):
    rng = np.random.default_rng(7)
    return [robot.random_q(rng) for _ in range(60)]


def _twisted(robot, q):
    return torsion.twisted(core.layout(robot.tube_table, q)[3])


def test_jacobian_matches_central_differences(robot, samples):
    q = next(q for q in samples if _twisted(robot, q))
    uz = np.array([0.7, -1.3, 2.1])
    _, B = torsion.residual(robot.tube_table, q, uz, robot.max_step)
    h = 1e-6
    fd = np.empty_like(B)
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd[:, k] = (torsion.residual(robot.tube_table, q, uz + e, robot.max_step)[0]
                    - torsion.residual(robot.tube_table, q, uz - e, robot.max_step)[0]) / (2 * h)
    assert np.max(np.abs(B - fd)) <= 1e-7 * np.max(np.abs(B))


def test_untwisted_configurations_need_no_torsion(robot, samples):
    untwisted = [q for q in samples if not _twisted(robot, q)]
    assert untwisted  # the set has both kinds
    for q in untwisted:
        assert not np.any(torsion.start(robot.tube_table, q, robot.max_step, TOLERANCE,
                                        MAX_ITER, 20))
        out = core.newton(robot.tube_table, q, np.zeros(6), np.zeros(robot.n + 2),
                          robot.max_step, TOLERANCE, MAX_ITER, 20)
        assert out[6] and out[2] == 0  # y_u(0) = 0 solves the full problem as it is


def test_reduced_solutions_solve_the_full_problem(robot, samples):
    """Where the reduced Newton converges, its start solves the full boundary problem
    (without an iteration in >= 90 % of the rows), and it is the equilibrium that the full
    Newton from zero finds in >= 90 % of the rows where that converges (multi-stable rows
    can differ: none of 802 twisted rows of 2000 random samples did)."""
    tp, w = robot.tube_table, np.zeros(6)
    twisted = [q for q in samples if _twisted(robot, q)]
    assert len(twisted) >= 15
    accepted = both = same = 0
    for q in twisted:
        start = torsion.start(tp, q, robot.max_step, TOLERANCE, MAX_ITER, 20)
        if not np.any(start):
            continue  # the reduced Newton failed: the full one starts from zero
        assert np.all(start[robot.n:] == 0.0)
        full = core.newton(tp, q, w, start, robot.max_step, TOLERANCE, MAX_ITER, 20)
        assert full[6]
        accepted += full[2] == 0
        cold = core.newton(tp, q, w, np.zeros(robot.n + 2), robot.max_step, TOLERANCE, MAX_ITER,
                           20)
        if cold[6]:
            both += 1
            same += np.max(np.abs(cold[0] - full[0])) <= 1e-8
    assert accepted >= 0.9 * len(twisted)
    assert same >= 0.9 * both
