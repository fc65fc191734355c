"""The unloaded problem reduced to torsion (:mod:`ctrqp.mechanics.torsion`): its Jacobian
against finite differences, its solutions against the full model's Newton."""

from __future__ import annotations

import numpy as np
import pytest

from ctrqp.mechanics import core, torsion
from ctrqp.mechanics.stages import MAX_ITER, TOLERANCE
from ctrqp.robot import preset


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


def _twisted_cases(robot, count):
    """``count`` pairs ``(q, u_z(0))``: random twisted configurations with segments of
    positive length, arbitrary torsion."""
    rng = np.random.default_rng(5)
    found = 0
    while found < count:
        q = robot.random_q(rng)
        curved, nominal = core.layout(robot.tube_table, q)[3:]
        if torsion.twisted(curved) and np.min(nominal) > 0.0:
            found += 1
            yield q, rng.normal(0.0, 3.0, robot.n)


@pytest.mark.parametrize("name", ["paper", "four_tube"])
def test_untwisted_segments_step_as_the_tableau(name):
    """Segments with at most one curved tube are advanced without the tableau
    (``integrate`` without ``jacobian``); with ``jacobian`` every segment goes through the
    tableau. The states, their columns along ``u_z(0)`` and the Jacobi nodes agree to
    round-off (the field is constant there), the frames to the tableau's discretisation."""
    robot = preset(name)
    tp, n = robot.tube_table, robot.n
    for q, uz in _twisted_cases(robot, 20):
        x, frame, nodes = torsion.integrate(tp, q, uz, robot.max_step, True, False)
        xt, ft, nt = torsion.integrate(tp, q, uz, robot.max_step, True, True)
        assert np.allclose(x, xt[:, :1 + n], rtol=0, atol=1e-12 * max(1.0, np.abs(x).max()))
        assert nodes.shape == nt.shape
        assert np.allclose(nodes, nt, rtol=0, atol=1e-12 * max(1.0, np.abs(nodes).max()))
        assert np.max(np.abs(frame[:, 0] - ft[:, 0])) <= 1e-9


def _reduced_field(tp, present, curved):
    """The reduced problem with the frame (module notes of ``torsion`` and ``reduced_frame``)
    on one segment, in arc length: ``[theta_2..theta_n, u_1z..u_nz, psi_1, R, p]``."""
    n = tp.shape[0]
    K = tp[present, 0].sum()

    def field(_, y):
        theta = np.r_[0.0, y[:n - 1]]
        uz = y[n - 1:2 * n - 1]
        R = y[2 * n:2 * n + 9].reshape(3, 3)
        w = np.where(curved, tp[:, 0] * tp[:, 2] / K, 0.0)
        ux, uy = np.sum(w * np.cos(theta)), np.sum(w * np.sin(theta))
        uiy = -np.sin(theta) * ux + np.cos(theta) * uy
        duz = np.where(curved, -tp[:, 2] * tp[:, 0] / tp[:, 1] * uiy, 0.0)
        dtheta = np.where(present, uz - uz[0], 0.0)[1:]
        hat = np.array([[0.0, -uz[0], uy], [uz[0], 0.0, -ux], [-uy, ux, 0.0]])
        return np.r_[dtheta, duz, uz[0], (R @ hat).ravel(), R[:, 2]]

    return field


@pytest.mark.parametrize("name", ["paper", "four_tube"])
def test_reduced_integration_solves_the_reduced_problem(name):
    """``integrate`` without ``jacobian`` (the tableau where two curved tubes overlap, the
    constant field and the helix elsewhere) against SciPy's DOP853 at rtol 1e-12 on the
    reduced problem with the frame, segment by segment, from arbitrary ``u_z(0)``: states
    and frame within the tableau's discretisation error."""
    from scipy.integrate import solve_ivp

    from ctrqp.mechanics.reduced_frame import initial

    robot = preset(name)
    tp, n = robot.tube_table, robot.n
    for q, uz in _twisted_cases(robot, 8):
        present, curved, nominal = core.layout(tp, q)[2:]
        x, frame, _ = torsion.integrate(tp, q, uz, robot.max_step, True, False)
        x0, F0 = initial(tp, q, uz, True, False)
        y = np.r_[x0[:, 0], F0[:, 0]]
        for g in range(nominal.shape[0]):
            if nominal[g] > 0.0:
                y = solve_ivp(_reduced_field(tp, present[g], curved[g]), (0.0, nominal[g]), y,
                              method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
        assert np.max(np.abs(x[:, 0] - y[:2 * n])) <= 1e-9 * max(1.0, np.abs(y[:2 * n]).max())
        assert np.max(np.abs(frame[:, 0] - y[2 * n:])) <= 1e-9


@pytest.mark.parametrize("a, w, theta0, theta1, length", [
    (8.0, 3.0, 0.4, 1.3, 0.06),     # bent and twisted
    (0.5, 0.3, -2.0, -2.004, 0.05),  # a rotation angle below SERIES_BELOW
    (0.0, 4.0, 0.0, 0.0, 0.08),     # no tube curved: twist alone
    (0.0, 0.0, 0.0, 0.0, 0.03),     # straight
    (12.0, -20.0, 2.0, 0.9, 0.1),
])
def test_helix_is_the_frame_equation_solved(a, w, theta0, theta1, length):
    """:func:`~ctrqp.mechanics.reduced_frame.helix` against SciPy's DOP853 at rtol 1e-12 on
    ``R' = R u^``, ``p' = R e3`` with ``u = (a cos theta, a sin theta, u_1z)``, ``theta``
    linear and ``u_1z = w - theta'``."""
    from scipy.integrate import solve_ivp

    from ctrqp.mechanics.reduced_frame import helix

    rate = (theta1 - theta0) / length
    u1z = w - rate
    c, s = np.cos(0.7), np.sin(0.7)
    R0 = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
        [[1.0, 0.0, 0.0], [0.0, np.cos(0.3), -np.sin(0.3)], [0.0, np.sin(0.3), np.cos(0.3)]])
    p0 = np.array([0.01, -0.02, 0.05])

    def field(t, y):
        R = y[:9].reshape(3, 3)
        th = theta0 + rate * t
        u = np.array([a * np.cos(th), a * np.sin(th), u1z])
        hat = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        return np.r_[(R @ hat).ravel(), R[:, 2]]

    ref = solve_ivp(field, (0.0, length), np.r_[R0.ravel(), p0], method="DOP853",
                    rtol=1e-12, atol=1e-14).y[:, -1]
    F = np.r_[R0.ravel(), p0][:, None].copy()
    helix(F, theta0, theta1, a, w, length)
    assert np.max(np.abs(F[:9, 0] - ref[:9])) <= 1e-11
    assert np.max(np.abs(F[9:, 0] - ref[9:])) <= 1e-12
