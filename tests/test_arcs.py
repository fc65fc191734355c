"""Untwisted unloaded configurations in closed form (:mod:`ctrqp.mechanics.arcs`): the tip
frames and the spatial Jacobian against the full model's solve and derivative propagation."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ctrqp.mechanics import core, torsion
from ctrqp.mechanics.arcs import untwisted_jacobians, untwisted_poses
from ctrqp.robot import preset


@pytest.mark.parametrize("name", ["paper", "two_tube", "four_tube"])
def test_closed_form_jacobian_is_the_propagated_one(name):
    """J and Jp of every untwisted row within 1e-8 (relative) of ``robot.kinematics``, the
    frames those of :func:`untwisted_poses`; twisted rows are left alone."""
    robot = preset(name)
    rng = np.random.default_rng(2)
    qs = np.array([robot.random_q(rng) for _ in range(100)])
    tp, every = robot.tube_table, np.ones(len(qs), bool)
    done, tips, rotations, J, Jp = untwisted_jacobians(tp, qs, every)
    frames = untwisted_poses(tp, qs, every)
    twisted = np.array([torsion.twisted(core.layout(tp, q)[3]) for q in qs])
    assert np.array_equal(done, ~twisted) and done.sum() >= 5
    assert np.array_equal(tips, frames[1]) and np.array_equal(rotations, frames[2])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in np.flatnonzero(done):
            kin = robot.kinematics(qs[i])
            assert np.max(np.abs(J[i] - kin.J)) <= 1e-8 * np.max(np.abs(kin.J))
            assert np.max(np.abs(Jp[i] - kin.Jp)) <= 1e-8 * np.max(np.abs(kin.Jp))
    assert not np.any(J[twisted]) and not np.any(tips[twisted])


def test_closed_form_jacobian_matches_differences_of_the_closed_form(robot):
    """Independent of the model: central differences of the closed-form frames."""
    rng = np.random.default_rng(4)
    tp = robot.tube_table
    q = next(q for q in (robot.random_q(rng) for _ in range(100))
             if not torsion.twisted(core.layout(tp, q)[3]))
    J = untwisted_jacobians(tp, q[None], np.ones(1, bool))[3][0]
    h = 1e-7
    for k in range(q.size):
        e = np.zeros(q.size)
        e[k] = h
        _, p1, R1 = untwisted_poses(tp, (q + e)[None], np.ones(1, bool))
        _, p0, R0 = untwisted_poses(tp, (q - e)[None], np.ones(1, bool))
        _, p, R = untwisted_poses(tp, q[None], np.ones(1, bool))
        dR = (R1[0] - R0[0]) / (2 * h)
        W = dR @ R[0].T
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        v = (p1[0] - p0[0]) / (2 * h) - np.cross(w, p[0])
        assert np.allclose(J[:, k], np.r_[v, w], rtol=0, atol=1e-6 * np.max(np.abs(J)))
