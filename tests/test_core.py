"""The numba core's building blocks: jet arithmetic against closed-form derivatives, the
fused first-order right-hand side against the generic jet one, segments and step counts."""

from __future__ import annotations

import numpy as np
import pytest

import ctrqp
from ctrqp.mechanics import core, jets

M, R = 7, 3  # directions, second-order rows (pairs (a, b), a < R, a <= b < M)
PAIRS = [(a, b) for a in range(R) for b in range(a, M)]


def jet(value, grad, hess):
    """Jet row of a function with gradient ``grad`` (M,) and Hessian ``hess`` (M x M)."""
    return np.r_[value, grad, [hess[a, b] for a, b in PAIRS]]


def random_function(rng):
    g = rng.normal(size=M)
    H = rng.normal(size=(M, M))
    return rng.normal(), g, H + H.T


@pytest.fixture
def rng():
    return np.random.default_rng(5)


def test_pair_count():
    assert jets.pair_count(M, R) == len(PAIRS)
    assert jets.pair_count(12, 6) == 57


def test_product_and_fma_match_the_product_rule(rng):
    (fa, ga, Ha), (fb, gb, Hb) = random_function(rng), random_function(rng)
    T = np.zeros((4, 1 + M + len(PAIRS)))
    T[0], T[1] = jet(fa, ga, Ha), jet(fb, gb, Hb)
    expected = jet(fa * fb, fa * gb + fb * ga,
                   fa * Hb + fb * Ha + np.outer(ga, gb) + np.outer(gb, ga))
    jets.jmul(T, 2, 0, 1, M, R)
    np.testing.assert_allclose(T[2], expected, rtol=1e-13, atol=1e-13)
    T[3] = T[0]
    jets.jfma(T, 3, 0, 1, -2.0, M, R)
    np.testing.assert_allclose(T[3], T[0] - 2.0 * expected, rtol=1e-13, atol=1e-12)


def test_sincos_match_the_chain_rule(rng):
    f, g, H = random_function(rng)
    T = np.zeros((3, 1 + M + len(PAIRS)))
    T[0] = jet(f, g, H)
    jets.jsincos(T, 1, 2, 0, M, R)
    np.testing.assert_allclose(T[1], jet(np.sin(f), np.cos(f) * g,
                                         np.cos(f) * H - np.sin(f) * np.outer(g, g)),
                               rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(T[2], jet(np.cos(f), -np.sin(f) * g,
                                         -np.sin(f) * H - np.cos(f) * np.outer(g, g)),
                               rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("dirs", [(), (1,), (4,), (0, 5), (2, 6)])
def test_sparse_product_equals_dense(rng, dirs):
    """A jet with no second order and few first-order directions (a segment length, a force
    component) times a dense jet, with and without accumulation and sign."""
    grad = np.zeros(M)
    grad[list(dirs)] = rng.normal(size=len(dirs))
    f, g, H = random_function(rng)
    T = np.zeros((5, 1 + M + len(PAIRS)))
    T[0] = jet(rng.normal(), grad, np.zeros((M, M)))
    T[1] = jet(f, g, H)
    T[3] = T[4] = rng.normal(size=T.shape[1])
    sp = np.zeros((1, M + 1), np.int64)
    jets.sparsity(T, 0, M, sp, 0)
    assert sp[0, 0] == len(dirs)
    jets.jmul(T, 2, 0, 1, M, R)
    dense = T[2].copy()
    jets.jmul_sparse(T, 2, 0, 1, 1.0, False, M, R, sp, 0)
    np.testing.assert_allclose(T[2], dense, rtol=1e-14, atol=1e-14)
    jets.jfma(T, 3, 0, 1, -1.0, M, R)
    jets.jmul_sparse(T, 4, 0, 1, -1.0, True, M, R, sp, 0)
    np.testing.assert_allclose(T[4], T[3], rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize(("m", "r"), [(0, 0), (5, 0), (17, 0), (12, 6), (6, 6), (7, 3), (9, 9)])
def test_fused_rhs_equals_generic_jets(rng, m, r):
    """The hand-fused kernels (values, first order, second order) against the generic jet
    right-hand side, on random jets and every present / curved pattern kind. The length and
    force jets carry first order only, as in the core."""
    robot = ctrqp.paper_robot()
    tp = robot.tube_table
    n = robot.n
    present = np.array([[1, 1, 1], [1, 1, 0], [1, 0, 0], [1, 1, 1]], np.bool_)
    curved = np.array([[1, 1, 1], [0, 1, 0], [1, 0, 0], [0, 0, 0]], np.bool_)
    T = rng.normal(size=(core.work_rows(n), 1 + m + jets.pair_count(m, r)))
    T[:3 * n + 9, 1 + m:] = 0.0  # inputs and length: no second order
    y, d, wk = 18, 60, 150
    sp = np.zeros((4, m + 1), np.int64)
    rows = slice(d, d + core.state_size(n))
    for g in range(present.shape[0]):
        T1, T2 = T.copy(), T.copy()
        core.rhs(T1, y, d, g, tp, present, curved, m, r, wk, sp)
        core.evaluate_rhs(T2, y, d, g, tp, present, curved, m, r, wk, sp)
        np.testing.assert_allclose(T2[rows], T1[rows], rtol=1e-13,
                                   atol=1e-13 * np.abs(T1[rows]).max())


def test_layout_segments_and_ties():
    robot = ctrqp.paper_robot()
    q = robot.q_from([0.0, 0.0, 0.0], [0.0251, 0.0203, 0.0752])
    s_dep, e_dep, present, curved, nominal = core.layout(robot.tube_table, q)
    ends = q[1::2] + robot.lengths
    assert s_dep[0] == -1  # the first segment starts at the fixed base plane
    assert curved[-1].tolist() == [True, False, False]  # tube 1's curved tip
    assert np.isclose(nominal.sum(), ends[0])
    assert np.all(nominal >= 0)
    # the last segment ends at tube 1's end, with only tube 1 present
    assert e_dep[-1] == 0 and present[-1].tolist() == [True, False, False]
    # tube 3's transition (s_e,3 - 50 mm > 0) and end are breakpoints moved by beta_3
    assert list(e_dep).count(2) == 2
    # ties: equal ends are ordered outer tube first and give an empty segment
    q_tie = robot.q_from([0.0, 0.0, 0.0], [0.0, 0.05, 0.07])
    _, e_dep, present, _, nominal = core.layout(robot.tube_table, q_tie)
    assert e_dep[-2] == 1 and e_dep[-1] == 0 and nominal[-1] == 0.0


def test_segment_steps():
    assert core.segment_steps(0.0, 0.003) == 1
    assert core.segment_steps(1e-6, 0.003) == 2
    assert core.segment_steps(0.030, 0.003) == 10  # round lengths are away from the jumps
    assert core.segment_steps(0.030 + 2e-6, 0.003) == 10
    assert core.segment_steps(0.030 - 2e-6, 0.003) == 10


def test_load_curvatures_bound_the_bending_moment_of_the_load():
    """``load_curvatures`` bounds ``|m_xy^b| / sum E I`` of a loaded equilibrium at every
    sample of each segment (global equilibrium, independent of the solve) and is zero
    without a load; the step counts then grow only where the bound passes
    ``LOAD_CURVATURE_SCALE``."""
    robot = ctrqp.paper_robot()
    tp = robot.tube_table
    q = robot.q_from([0.3, -1.1, 2.0], [0.06, 0.05, 0.1])
    w = np.array([0.25, -0.3, -0.35, 3e-3, -2e-3, 4e-3])
    _, _, present, curved, nominal = core.layout(tp, q)
    assert not core.load_curvatures(tp, present, nominal, np.zeros(6)).any()
    bends = core.load_curvatures(tp, present, nominal, w)
    shape = robot.solve(q, w)
    ends = np.cumsum(nominal)
    starts = ends - nominal
    stiffness = present @ tp[:, 0]
    for s, m in zip(shape.s, shape.moment, strict=True):
        g = np.flatnonzero((starts <= s + 1e-12) & (s <= ends + 1e-12))
        assert np.hypot(m[0], m[1]) <= (bends[g] * stiffness[g]).max() * (1 + 1e-9)
    base = [core.steps_of(tp, nominal, curved, g, robot.max_step, 0.0) for g in range(len(ends))]
    steps = [core.steps_of(tp, nominal, curved, g, robot.max_step, b) for g, b in enumerate(bends)]
    assert core.path_rows(tp, q, w, robot.max_step) == 1 + sum(steps)  # no empty segment
    assert core.path_rows(tp, q, np.zeros(6), robot.max_step) == 1 + sum(base)
    assert sum(steps) > sum(base)  # the case refines the straight segment of tube 1 alone
    for g, b in enumerate(bends):
        assert steps[g] >= base[g]
        assert (steps[g] > base[g]) <= (b > core.LOAD_CURVATURE_SCALE)
    extreme = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1e3])  # no equilibrium: a bounded cost
    bends = core.load_curvatures(tp, present, nominal, extreme)
    for g in range(nominal.size):
        base = core.steps_of(tp, nominal, curved, g, robot.max_step, 0.0)
        steps = core.steps_of(tp, nominal, curved, g, robot.max_step, bends[g])
        assert steps <= core.MAX_LOAD_REFINEMENT * base + 1


def test_cross_product_equals_products(rng):
    T = np.zeros((12, 1 + M + len(PAIRS)))
    for r in range(6):
        T[r] = jet(*random_function(rng))
    jets.jcross(T, 6, 0, 3, M, R)
    for row, (i, j) in enumerate([(1, 2), (2, 0), (0, 1)]):
        jets.jmul(T, 9, i, 3 + j, M, R)
        jets.jfma(T, 9, j, 3 + i, -1.0, M, R)
        np.testing.assert_allclose(T[6 + row], T[9], rtol=1e-13, atol=1e-12)


def test_chord_with_broyden_updates_reaches_the_newton_solution():
    """Value-only quasi-Newton iterations from a neighbour's boundary Jacobian converge to the
    equilibrium Newton finds, on a loaded configuration one control step away."""
    robot = ctrqp.paper_robot()
    tp = robot.tube_table
    q0 = robot.q_from([1.0, -0.5, 2.5], [0.0312, 0.0347, 0.0523])
    w = np.array([0.05, -0.1, -0.2, 1e-3, 0.0, -1e-3])
    yu0, res0, _, B, _, _, ok0, _ = core.newton(tp, q0, w, np.zeros(5), robot.max_step, 1e-10, 30,
                                             20)
    assert ok0 and res0 <= 1e-10
    q1 = q0 + np.array([0.01, -5e-4, -0.0075, 7.5e-4, 0.005, 2.5e-4])
    yu, res, its, _, evals, ok = core.chord(tp, q1, w, yu0, B, robot.max_step, 1e-10, 10)
    assert ok and res <= 1e-10 and its >= 2
    assert evals == (its + 1) * core.evaluate(tp, q1, w, yu, np.zeros((17, 0)), 0, np.zeros(0),
                                              robot.max_step)[4]
    ref = core.newton(tp, q1, w, yu0, robot.max_step, 1e-12, 30, 20)[0]
    np.testing.assert_allclose(yu, ref, atol=1e-9)


def _residual(tp, q, w, yu, max_step):
    b = core.evaluate(tp, q, w, yu, np.zeros((17, 0)), 0, np.zeros(0), max_step)[1]
    return np.max(np.abs(b[:, 0]))


def test_chord_that_gives_up_returns_its_best_iterate():
    """Where the iterations stop short of the tolerance, they return the iterate of least
    residual (Newton goes on from there): after one iteration that halves the residual, that
    iterate; where the first step makes the residual grow (a Jacobian of the wrong sign), the
    start itself."""
    robot = ctrqp.paper_robot()
    tp, ms = robot.tube_table, robot.max_step
    q0 = robot.q_from([1.0, -0.5, 2.5], [0.0312, 0.0347, 0.0523])
    w = np.array([0.05, -0.1, -0.2, 1e-3, 0.0, -1e-3])
    yu0, _, _, B, _, _, ok0, _ = core.newton(tp, q0, w, np.zeros(5), ms, 1e-10, 30, 20)
    assert ok0
    q1 = q0 + np.array([0.01, -5e-4, -0.0075, 7.5e-4, 0.005, 2.5e-4])
    start = _residual(tp, q1, w, yu0, ms)
    yu, res, its, _, _, ok = core.chord(tp, q1, w, yu0, B, ms, 1e-10, 1)
    assert not ok and its == 1 and res < 0.5 * start
    assert res == _residual(tp, q1, w, yu, ms)
    yu, res, its, _, _, ok = core.chord(tp, q1, w, yu0, -B, ms, 1e-10, 10)
    assert not ok and its == 1
    assert np.array_equal(yu, yu0) and res == start
