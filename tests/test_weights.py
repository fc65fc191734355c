"""Adaptive joint-limit weights W(q) of Section IV-A and their analytic q-derivative."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import ctrqp
from ctrqp.errors import ConfigurationError, RobotDefinitionError
from ctrqp.weights import joint_limit_weights, joint_limit_weights_derivative

GMIN, GMAX = 0.010, 0.200  # the paper robot's limits (Table 2)


def paper_w(g: float, lo: float = GMIN, hi: float = GMAX) -> float:
    """The paper's w_i, typed literally from Section IV-A."""
    gbar = (lo + hi) / 2
    return 1 + abs((hi - lo) ** 2 * (g - gbar) / (2 * (hi - g) ** 2 * (g - lo) ** 2))



def sub_robot(n: int):
    return ctrqp.Robot(ctrqp.paper_robot().tubes[:n])


def test_middle_of_range_is_one(robot):
    q = robot.q_from(alpha=[0.3, 2.0, -1.0], gamma=[0.105, 0.105, 0.105])
    w = joint_limit_weights(robot, q)
    assert w.shape == (6,)
    np.testing.assert_allclose(w, np.ones(6), rtol=0, atol=1e-12)
    dW = joint_limit_weights_derivative(robot, q)
    assert dW.shape == (6, 6)
    # the kink of |.| at gamma = g_bar: derivative taken as 0 (mean of the one-sided values)
    np.testing.assert_array_equal(dW, np.zeros((6, 6)))


@pytest.mark.parametrize("gamma", [[0.025, 0.02, 0.075], [0.011, 0.15, 0.1], [0.19, 0.05, 0.012]])
def test_closed_form(robot, gamma):
    q = robot.q_from(alpha=[0.1, -0.2, 0.3], gamma=gamma)
    w = joint_limit_weights(robot, q)
    np.testing.assert_array_equal(w[0::2], np.ones(3))  # alphas are not weighted
    g = robot.exposed_lengths(q)
    np.testing.assert_allclose(w[1::2], [paper_w(x) for x in g], rtol=1e-12)
    assert np.all(w >= 1.0)


def test_symmetric_and_growing_towards_limits(robot):
    gbar = (GMIN + GMAX) / 2
    values = []
    for d in [0.0, 0.02, 0.05, 0.08, 0.09, 0.0949]:
        lo = joint_limit_weights(robot, robot.q_from([0, 0, 0], [gbar - d, 0.02, 0.05]))[1]
        hi = joint_limit_weights(robot, robot.q_from([0, 0, 0], [gbar + d, 0.02, 0.05]))[1]
        assert lo == pytest.approx(hi, rel=1e-9)
        values.append(lo)
    assert np.all(np.diff(values) > 0)
    assert values[-1] > 1e4


def test_derivative_against_central_differences(robot):
    rng = np.random.default_rng(1)
    h = 1e-7
    for _ in range(20):
        q = robot.random_q(rng, gamma_range=(0.012, 0.19))
        dW = joint_limit_weights_derivative(robot, q)
        fd = np.empty((6, 6))
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            fd[:, k] = (joint_limit_weights(robot, q + e) - joint_limit_weights(robot, q - e)) / (
                2 * h)
        scale = np.abs(dW).max()
        np.testing.assert_allclose(fd, dW, rtol=0, atol=1e-6 * scale)
        # structure: alpha rows / columns vanish, gamma_i couples beta_i (+) and beta_{i+1} (-)
        np.testing.assert_array_equal(dW[0::2], 0.0)
        np.testing.assert_array_equal(dW[:, 0::2], 0.0)
        for i in range(2):
            r = 2 * i + 1
            assert dW[r, r + 2] == -dW[r, r]
        assert dW[5, 5] != 0.0 and np.count_nonzero(dW[5]) == 1


@pytest.mark.parametrize("n", [1, 2])
def test_other_tube_counts(n):
    r = sub_robot(n)
    rng = np.random.default_rng(n)
    h = 1e-7
    for _ in range(5):
        q = r.random_q(rng, gamma_range=(0.015, 0.19))
        w = joint_limit_weights(r, q)
        assert w.shape == (2 * n,)
        np.testing.assert_allclose(w[1::2], [paper_w(g) for g in r.exposed_lengths(q)],
                                   rtol=1e-12)
        dW = joint_limit_weights_derivative(r, q)
        for k in range(2 * n):
            e = np.zeros(2 * n)
            e[k] = h
            fd = (joint_limit_weights(r, q + e) - joint_limit_weights(r, q - e)) / (2 * h)
            np.testing.assert_allclose(fd, dW[:, k], rtol=0, atol=1e-6 * np.abs(dW).max())


@pytest.mark.parametrize("gamma, tube", [
    ([0.005, 0.02, 0.05], 1),  # below it
    ([0.0, 0.02, 0.05], 1),  # inner tube fully retracted
    ([0.25, 0.02, 0.05], 1),  # beyond it
    ([0.05, 0.02, 0.009], 3),
])
def test_outside_limits_raises(robot, gamma, tube):
    q = robot.q_from(alpha=[0, 0, 0], gamma=gamma)
    for f in (joint_limit_weights, joint_limit_weights_derivative):
        with pytest.raises(ConfigurationError, match=rf"tube {tube}.*gamma_{tube}.*0\.01.*0\.2"):
            f(robot, q)


def test_at_and_near_limits_never_inf_or_nan(robot):
    # q_from rounds: a gamma requested at a limit comes out at it or an ulp either side
    for g in (GMIN, GMAX):
        q = robot.q_from(alpha=[0, 0, 0], gamma=[g, 0.02, 0.05])
        if not GMIN < robot.exposed_lengths(q)[0] < GMAX:
            with pytest.raises(ConfigurationError, match="tube 1"):
                joint_limit_weights(robot, q)
    for k in range(3, 18):
        for g in (GMIN, GMAX, GMIN + 10.0**-k, GMAX - 10.0**-k):
            q = robot.q_from(alpha=[0, 0, 0], gamma=[g, 0.02, 0.05])
            try:
                w = joint_limit_weights(robot, q)
                dW = joint_limit_weights_derivative(robot, q)
            except ConfigurationError:
                continue
            assert np.all(np.isfinite(w)) and np.all(np.isfinite(dW))


def test_invalid_q_raises(robot):
    with pytest.raises(ConfigurationError):
        joint_limit_weights(robot, np.zeros(5))
    q = robot.q_from(alpha=[0, 0, 0], gamma=[0.05, 0.05, 0.05])
    q[3] = np.nan
    with pytest.raises(ConfigurationError):
        joint_limit_weights_derivative(robot, q)


def test_infinite_limits_raise():
    tubes = tuple(dataclasses.replace(t, gamma_max=math.inf) for t in ctrqp.paper_robot().tubes)
    r = ctrqp.Robot(tubes)
    q = r.q_from(alpha=[0, 0, 0], gamma=[0.05, 0.05, 0.05])
    with pytest.raises(RobotDefinitionError, match="finite"):
        joint_limit_weights(r, q)


def test_one_call_path_is_the_step_by_step_formula(robot):
    """The weights computed in one kernel call (exposed lengths, limits and weights) are the
    bits of the exposed lengths fed to the formula, on random joint vectors."""
    from ctrqp import weights

    rng = np.random.default_rng(3)
    lo, hi = robot.gamma_limits
    for _ in range(200):
        q = robot.random_q(rng)
        weights._LAST.clear()
        w, slope = weights._weights_and_slopes(robot, q)
        w0, slope0 = weights._weight_terms(robot.exposed_lengths(q), lo, hi)
        np.testing.assert_array_equal(w, w0)
        np.testing.assert_array_equal(slope, slope0)
