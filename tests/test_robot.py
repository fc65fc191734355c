"""Tube / Robot description: derived quantities, the paper preset, joint-space helpers and
validation with named errors (issue 2, "Robot description")."""

from __future__ import annotations

import itertools
import math
import re
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from ctrqp import ConfigurationError, Robot, RobotDefinitionError, Tube, paper_robot

HYPOTHESIS = settings(max_examples=60, deadline=None,
                      suppress_health_check=[HealthCheck.too_slow])

GOOD = dict(inner_diameter=0.64e-3, outer_diameter=0.84e-3, straight_length=0.5,
            curved_length=0.04, curvature=20.0, youngs_modulus=60e9, shear_modulus=23.1e9,
            gamma_min=0.01, gamma_max=0.2)


def tube(**changes) -> Tube:
    return Tube(**{**GOOD, **changes})


# --------------------------------------------------------------------------- derived values
def test_derived_section_properties_and_lengths():
    t = tube()
    inertia = math.pi * ((0.84e-3) ** 4 - (0.64e-3) ** 4) / 64.0
    assert t.second_moment == pytest.approx(inertia, rel=1e-14)
    assert t.polar_moment == pytest.approx(2.0 * inertia, rel=1e-14)
    assert t.bending_stiffness == pytest.approx(60e9 * inertia, rel=1e-14)
    assert t.torsional_stiffness == pytest.approx(23.1e9 * 2.0 * inertia, rel=1e-14)
    assert t.length == pytest.approx(0.54, rel=1e-14)
    # a solid rod (inner diameter 0) is allowed: I = pi d^4 / 64
    rod = tube(inner_diameter=0.0)
    assert rod.second_moment == pytest.approx(math.pi * (0.84e-3) ** 4 / 64.0, rel=1e-14)


def test_paper_robot_matches_table_2():
    robot = paper_robot()
    assert robot.n == 3 and robot.dof == 6
    table = {  # ID, OD, straight, curved (mm), curvature (1/m)
        1: (0.640, 0.840, 500, 40, 20.0),
        2: (0.953, 1.270, 250, 50, 10.0),
        3: (1.400, 1.600, 100, 50, 5.0),
    }
    for k, t in enumerate(robot.tubes, start=1):
        inner, outer, ls, lc, kappa = table[k]
        assert t.inner_diameter == pytest.approx(inner * 1e-3, rel=1e-12), f"tube {k}"
        assert t.outer_diameter == pytest.approx(outer * 1e-3, rel=1e-12), f"tube {k}"
        assert t.straight_length == pytest.approx(ls * 1e-3, rel=1e-12), f"tube {k}"
        assert t.curved_length == pytest.approx(lc * 1e-3, rel=1e-12), f"tube {k}"
        assert t.curvature == pytest.approx(kappa, rel=1e-12), f"tube {k}"
        assert t.youngs_modulus == pytest.approx(60e9, rel=1e-12)
        assert t.shear_modulus == pytest.approx(23.1e9, rel=1e-12)
        assert t.gamma_min == pytest.approx(0.010, rel=1e-12)
        assert t.gamma_max == pytest.approx(0.200, rel=1e-12)
    np.testing.assert_allclose(robot.lengths, [0.54, 0.30, 0.15], rtol=1e-12)
    lo, hi = robot.gamma_limits
    np.testing.assert_allclose(lo, 0.01, rtol=1e-12)
    np.testing.assert_allclose(hi, 0.2, rtol=1e-12)


# --------------------------------------------------------------------------- tube validation
@pytest.mark.parametrize(("changes", "words"), [
    (dict(inner_diameter=0.84e-3), "inner"),
    (dict(inner_diameter=1.0e-3), "inner"),
    (dict(inner_diameter=-1e-4), "inner"),
    (dict(outer_diameter=0.0, inner_diameter=0.0), "inner"),
    (dict(straight_length=0.0), "straight_length"),
    (dict(straight_length=-0.1), "straight_length"),
    (dict(curved_length=0.0), "curved_length"),
    (dict(curved_length=-0.01), "curved_length"),
    (dict(youngs_modulus=0.0), "youngs_modulus"),
    (dict(youngs_modulus=-60e9), "youngs_modulus"),
    (dict(shear_modulus=0.0), "shear_modulus"),
    (dict(shear_modulus=-1.0), "shear_modulus"),
    (dict(curvature=-1.0), "curvature"),
    (dict(gamma_min=-0.01), "gamma"),
    (dict(gamma_min=0.3, gamma_max=0.2), "gamma"),
    (dict(gamma_min=0.2, gamma_max=0.2), "gamma"),
])
def test_tube_rejects_invalid_values(changes, words):
    with pytest.raises(RobotDefinitionError, match=words):
        tube(**changes)


@pytest.mark.parametrize("name", ["inner_diameter", "outer_diameter", "straight_length",
                                  "curved_length", "curvature", "youngs_modulus",
                                  "shear_modulus", "gamma_min"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.0", None])
def test_tube_rejects_non_finite_or_non_numbers(name, bad):
    with pytest.raises(RobotDefinitionError, match=name):
        tube(**{name: bad})


def test_tube_gamma_max_nan_rejected_inf_allowed():
    with pytest.raises(RobotDefinitionError, match="gamma_max"):
        tube(gamma_max=math.nan)
    assert tube(gamma_max=math.inf).gamma_max == math.inf


def test_straight_tube_is_valid():
    assert tube(curvature=0.0).curvature == 0.0


# --------------------------------------------------------------------------- robot validation
def test_robot_rejects_no_tubes_and_non_tubes():
    with pytest.raises(RobotDefinitionError):
        Robot(())
    with pytest.raises(RobotDefinitionError, match="tube 2"):
        Robot((tube(), "not a tube"))


def test_robot_rejects_tubes_that_do_not_nest():
    t1, t2, t3 = paper_robot().tubes
    with pytest.raises(RobotDefinitionError, match=r"tubes 2 and 3"):
        Robot((t1, t3, t2))
    with pytest.raises(RobotDefinitionError, match=r"tubes 1 and 2"):
        Robot((t2, t1, t3))
    fat = tube(inner_diameter=0.7e-3, outer_diameter=1.0e-3)  # OD 1.0 mm > ID 0.953 mm
    with pytest.raises(RobotDefinitionError, match=r"tubes 1 and 2 do not nest"):
        Robot((fat, t2, t3))


# --------------------------------------------------------------------------- joint vectors

def test_check_q_accepts_valid_and_returns_floats(robot):
    q = robot.q_from([0.1, -0.2, 0.3], [0.03, 0.04, 0.08])
    out = robot.check_q(list(q))
    assert out.dtype == np.float64 and out.shape == (6,)
    np.testing.assert_array_equal(out, q)


@pytest.mark.parametrize("length", [0, 1, 5, 7, 12])
def test_q_of_wrong_length(robot, length):
    with pytest.raises(ConfigurationError, match="6 entries"):
        robot.check_q(np.zeros(length))
    with pytest.raises(ConfigurationError):
        robot.solve(np.zeros(length))


def test_q_of_wrong_shape(robot):
    with pytest.raises(ConfigurationError):
        robot.check_q(np.zeros((2, 3)))


@pytest.mark.parametrize("index", range(6))
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_q_non_finite(robot, index, bad):
    q = robot.q_from([0.0, 0.0, 0.0], [0.03, 0.04, 0.08])
    q[index] = bad
    with pytest.raises(ConfigurationError, match=rf"indices \[{index}\]"):
        robot.check_q(q)
    with pytest.raises(ConfigurationError):
        robot.solve(q)


@pytest.mark.parametrize("tube_index", [1, 2, 3])
def test_beta_positive(robot, tube_index):
    q = robot.q_from([0.0, 0.0, 0.0], [0.03, 0.04, 0.08])
    q[2 * tube_index - 1] = 1e-6
    with pytest.raises(ConfigurationError, match=rf"beta_{tube_index}"):
        robot.check_q(q)


def test_tube_ends_out_of_order(robot):
    # s_e = [0.10, 0.12, 0.08]: tube 1 ends before tube 2
    q = np.array([0.0, 0.10 - 0.54, 0.0, 0.12 - 0.30, 0.0, 0.08 - 0.15])
    with pytest.raises(ConfigurationError, match=r"tube 1 ends .* before tube 2"):
        robot.check_q(q)
    q = np.array([0.0, 0.15 - 0.54, 0.0, 0.07 - 0.30, 0.0, 0.08 - 0.15])
    with pytest.raises(ConfigurationError, match=r"tube 2 ends .* before tube 3"):
        robot.check_q(q)
    # equal ends are allowed (s_e,1 >= s_e,2 >= ...)
    q = robot.q_from([0.0, 0.0, 0.0], [0.0, 0.0, 0.08])
    robot.check_q(q)


def test_outermost_tube_must_be_exposed(robot):
    q = np.array([0.0, 0.1 - 0.54, 0.0, 0.05 - 0.30, 0.0, -0.16])  # s_e,3 = -0.01
    with pytest.raises(ConfigurationError, match="tube 3"):
        robot.check_q(q)


@pytest.mark.parametrize(("k", "value"), [(0, 0.005), (1, 0.005), (2, 0.005), (0, 0.21),
                                          (1, 0.21)])  # gamma_3 <= l_3 = 0.15 < gamma_max
def test_strict_gamma_limits(robot, k, value):
    gamma = np.array([0.03, 0.04, 0.08])
    gamma[k] = value
    q = robot.q_from([0.0, 0.0, 0.0], gamma)  # not strict: accepted
    np.testing.assert_allclose(robot.exposed_lengths(q), gamma, atol=1e-15)
    with pytest.raises(ConfigurationError, match=rf"gamma_{k + 1}"):
        robot.check_q(q, strict=True)
    with pytest.raises(ConfigurationError, match=rf"gamma_{k + 1}"):
        robot.q_from([0.0, 0.0, 0.0], gamma, strict=True)


def test_strict_gamma_limits_are_inclusive(robot):
    _, hi = robot.gamma_bounds
    np.testing.assert_allclose(hi, [0.2, 0.15, 0.15])  # gamma_2 <= l_2 - l_3 (base order)
    q = robot.q_from([0.0, 0.0, 0.0], [0.01, 0.15, 0.01], strict=True)
    robot.check_q(q, strict=True)


def test_strict_check_keeps_the_base_order(robot):
    q = robot.q_from([0.0, 0.0, 0.0], [0.01, 0.2, 0.01])  # beta_2 > beta_3
    with pytest.raises(ConfigurationError, match="bases out of order: beta_2"):
        robot.check_q(q, strict=True)
    free = Robot(robot.tubes, ordered_bases=False)
    free.check_q(q, strict=True)
    assert free.gamma_bounds[1].tolist() == [0.2, 0.2, 0.2]


def test_random_q_stays_in_the_joint_space(robot):
    rng = np.random.default_rng(3)
    for _ in range(200):
        robot.check_q(robot.random_q(rng), strict=True)


@pytest.mark.parametrize("ordered", [True, False], ids=["ordered", "free-bases"])
@pytest.mark.parametrize("gamma_range", [None, (0.01, 0.05)])
def test_random_qs_are_the_random_q_draws_bit_for_bit(robot, ordered, gamma_range):
    """At once where nothing is rejected (ordered bases), one by one otherwise (free bases
    reject samples whose tube ends do not fit): the same rows and the same generator state."""
    sampled = robot if ordered else Robot(robot.tubes, ordered_bases=False)
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    one_by_one = np.array([sampled.random_q(a, gamma_range=gamma_range) for _ in range(64)])
    at_once = sampled.random_qs(b, 64, gamma_range=gamma_range)
    assert np.array_equal(one_by_one, at_once)
    assert a.random() == b.random()


def test_q_from_rejects_bad_inputs(robot):
    with pytest.raises(ConfigurationError):
        robot.q_from([0.0, 0.0], [0.03, 0.04, 0.08])
    with pytest.raises(ConfigurationError):
        robot.q_from([0.0, 0.0, 0.0], [0.03, 0.04])
    with pytest.raises(ConfigurationError):
        robot.q_from([0.0, math.nan, 0.0], [0.03, 0.04, 0.08])
    with pytest.raises(ConfigurationError):
        robot.q_from([0.0, 0.0, 0.0], [0.03, -0.01, 0.08])
    with pytest.raises(ConfigurationError):
        robot.q_from([0.0, 0.0, 0.0], [0.03, 0.04, 0.0])
    # exposed lengths longer than the tubes (l_3 = 0.15 m), however long: named, no overflow
    for g3 in (0.16, 1e308):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with pytest.raises(ConfigurationError, match="at most the tube lengths"):
                robot.q_from([0.0, 0.0, 0.0], [0.01, 0.01, g3])


def test_solve_rejects_bad_wrench(robot):
    q = robot.q_from([0.0, 0.0, 0.0], [0.03, 0.04, 0.08])
    with pytest.raises(ConfigurationError):
        robot.solve(q, wrench=[0.0, 0.0, 0.0])
    with pytest.raises(ConfigurationError):
        robot.solve(q, wrench=[0.0, math.nan, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ConfigurationError):
        robot.solve(q, wrench=[0.0, 0.0, math.inf, 0.0, 0.0, 0.0])


# --------------------------------------------------------------------------- round trips
# gamma_1, gamma_2 > 0 here: equal tube ends (gamma_i = 0) hit the round-off bug tested in
# test_q_from_accepts_zero_exposed_length below
gammas = st.tuples(st.floats(1e-9, 0.2), st.floats(1e-9, 0.2), st.floats(1e-4, 0.15))
alphas = st.tuples(*[st.floats(-10.0, 10.0)] * 3)


@HYPOTHESIS
@given(alpha=alphas, gamma=gammas)
def test_q_from_exposed_lengths_round_trip(robot, alpha, gamma):
    gamma = np.array(gamma)
    assume(np.all(np.cumsum(gamma[::-1])[::-1] <= robot.lengths))
    q = robot.q_from(alpha, gamma)
    np.testing.assert_array_equal(q[0::2], alpha)
    assert np.all(q[1::2] <= 0.0)
    np.testing.assert_allclose(robot.exposed_lengths(q), gamma, rtol=0, atol=1e-15)
    # and back: q -> gamma -> q
    q2 = robot.q_from(q[0::2], robot.exposed_lengths(q))
    np.testing.assert_allclose(q2, q, rtol=0, atol=1e-15)
    # tube ends follow s_e,i = beta_i + l_i
    ends = q[1::2] + robot.lengths
    np.testing.assert_allclose(ends, np.cumsum(gamma[::-1])[::-1], rtol=0, atol=1e-15)


@pytest.mark.parametrize("gamma", [[0.0, 0.06295446926341054, 0.0001], [0.03, 0.0, 0.07],
                                   [0.0, 0.0, 0.1]])
def test_q_from_accepts_zero_exposed_length(robot, gamma):
    # BUG (ctrqp.robot, reported): q_from documents gamma_i >= 0 (equal tube ends are valid,
    # check_q allows s_e,i == s_e,i+1), but it builds beta_i = s_e,i - l_i and check_q
    # recomputes s_e,i = beta_i + l_i, so round-off can make s_e,1 < s_e,2 by one ulp and it
    # raises "tube ends out of order". Reproduction:
    #   paper_robot().q_from([0, 0, 0], [0.0, 0.06295446926341054, 0.0001])
    #   -> ConfigurationError: tube ends out of order: tube 1 ends at 0.0630545 m before tube 2
    #      at 0.0630545 m
    q = robot.q_from([0.0, 0.0, 0.0], gamma)
    np.testing.assert_allclose(robot.exposed_lengths(q), gamma, rtol=0, atol=1e-15)


def test_random_q_is_valid_and_within_limits(robot):
    rng = np.random.default_rng(7)
    for _ in range(50):
        q = robot.random_q(rng)
        robot.check_q(q, strict=True)
        assert np.all(q[1::2] <= 0.0)
        assert np.all((q[0::2] >= -math.pi) & (q[0::2] <= math.pi))


# --------------------------------------------------------------------------- hypothesis: bad input
finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e3, max_value=1e3)
anything = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(
    [0.0, -0.0, 1e-300, -1e-300, math.nan, math.inf, -math.inf]))
# tube parameters: any sign, NaN/inf, but magnitudes whose derived stiffness stays finite
# (overflowing magnitudes are the subject of test_tube_rejects_overflowing_stiffness)
tube_values = st.one_of(st.floats(min_value=-1e10, max_value=1e10), st.sampled_from(
    [0.0, -0.0, 1e-300, -1e-300, math.nan, math.inf, -math.inf]))


@HYPOTHESIS
@given(field=st.sampled_from(["inner_diameter", "outer_diameter", "straight_length",
                              "curved_length", "curvature", "youngs_modulus", "shear_modulus",
                              "gamma_min", "gamma_max"]),
       value=tube_values)
def test_random_tube_parameters_raise_named_error_or_are_valid(field, value):
    try:
        t = tube(**{field: value})
    except RobotDefinitionError as err:
        assert field.split("_")[0] in str(err) or "diameter" in str(err)
        return
    # accepted: then the tube is physically valid and its derived values are finite
    assert 0.0 <= t.inner_diameter < t.outer_diameter
    assert t.straight_length > 0 and t.curved_length > 0
    assert t.youngs_modulus > 0 and t.shear_modulus > 0 and t.curvature >= 0
    assert 0.0 <= t.gamma_min < t.gamma_max
    for v in (t.second_moment, t.polar_moment, t.bending_stiffness, t.torsional_stiffness,
              t.length):
        assert math.isfinite(v) and v > 0


@pytest.mark.parametrize("changes", [dict(inner_diameter=0.0, outer_diameter=1e77),
                                     dict(inner_diameter=0.0, outer_diameter=1e76)])
def test_tube_rejects_overflowing_stiffness(changes):
    # BUG (minor, ctrqp.robot, reported): a finite but absurd diameter or modulus makes the
    # derived I_i / E I_i overflow (math.OverflowError from ``second_moment``, or inf), and the
    # robot is accepted with infinite stiffness. "NaN/inf anywhere" should include the derived
    # quantities: a RobotDefinitionError is expected. Reproduction:
    #   Tube(inner_diameter=0.0, outer_diameter=1e77, straight_length=0.1, curved_length=0.05,
    #        curvature=5.0, youngs_modulus=60e9, shear_modulus=23e9).second_moment
    #   -> OverflowError: (34, 'Numerical result out of range')
    #   (outer_diameter=1e76: bending_stiffness = inf; Robot((t,)) accepted)
    with pytest.raises(RobotDefinitionError):
        t = tube(**changes)
        Robot((t,))


@HYPOTHESIS
@given(diams=st.lists(st.tuples(st.floats(0.0, 3e-3), st.floats(1e-5, 3e-3)), min_size=1,
                      max_size=4))
def test_random_robots_nest_or_raise(diams):
    tubes = []
    for inner, outer in diams:
        try:
            tubes.append(tube(inner_diameter=inner, outer_diameter=outer))
        except RobotDefinitionError as err:
            assert inner >= outer
            assert "diameter" in str(err)
            return
    nests = all(a.outer_diameter <= b.inner_diameter for a, b in itertools.pairwise(tubes))
    if nests:
        Robot(tuple(tubes))
        return
    with pytest.raises(RobotDefinitionError, match=r"tubes \d and \d do not nest"):
        Robot(tuple(tubes))


@HYPOTHESIS
@given(q=st.lists(anything, min_size=6, max_size=6))
def test_random_joint_vectors_raise_named_error_or_are_valid(robot, q):
    try:
        out = robot.check_q(q)
    except ConfigurationError as err:
        msg = str(err)
        assert re.search(r"indices|beta_\d|tube \d", msg), msg
        return
    assert np.all(np.isfinite(out))
    ends = out[1::2] + robot.lengths
    assert np.all(out[1::2] <= 0.0)
    assert ends[-1] > 0.0 and np.all(np.diff(ends) <= 0.0)
    gamma = robot.exposed_lengths(out)
    assert np.all(np.isfinite(gamma)) and np.all(gamma >= 0.0) and gamma[-1] > 0.0


@HYPOTHESIS
@given(q=st.lists(finite, min_size=6, max_size=6), strict=st.booleans())
def test_random_finite_joint_vectors_raise_configuration_error(robot, q, strict):
    """Finite but mostly invalid joint vectors: a named error, or a valid configuration."""
    try:
        out = robot.check_q(q, strict=strict)
    except ConfigurationError:
        return
    gamma = robot.exposed_lengths(out)
    if strict:
        lo, hi = robot.gamma_limits
        assert np.all(gamma >= lo) and np.all(gamma <= hi)


@HYPOTHESIS
@given(alpha=st.lists(anything, min_size=3, max_size=3),
       gamma=st.lists(anything, min_size=3, max_size=3))
def test_random_alpha_gamma_raise_named_error_or_are_valid(robot, alpha, gamma):
    try:
        q = robot.q_from(alpha, gamma)
    except ConfigurationError:
        return
    assert np.all(np.isfinite(q))
    np.testing.assert_allclose(robot.exposed_lengths(q), gamma, rtol=1e-12, atol=1e-15)


def test_valid_q_agrees_with_check_q(robot):
    """The one-call test of check_q's common case accepts exactly what the step-by-step checks
    accept: random joint vectors around the boundaries (bases at the plane, tube ends equal
    to within the tolerance, the outer tube barely exposed), some non-finite."""
    from ctrqp.description import ENDS_TOLERANCE
    from ctrqp.joint_space import valid_q

    rng = np.random.default_rng(7)
    lengths = robot.lengths
    accepted = 0
    for k in range(3000):
        ends = rng.choice([0.0, 0.05, 0.1, 0.15], size=3) + rng.choice(
            [0.0, ENDS_TOLERANCE, -ENDS_TOLERANCE, 2 * ENDS_TOLERANCE, 1e-3], size=3)
        q = np.zeros(6)
        q[0::2] = rng.uniform(-3, 3, 3)
        q[1::2] = np.minimum(ends - lengths, rng.choice([0.0, 1e-9], size=3, p=[0.9, 0.1]))
        if k % 50 == 0:
            q[rng.integers(6)] = rng.choice([math.nan, math.inf])
        try:
            robot.check_q(q)
            ok = True
        except ConfigurationError:
            ok = False
        assert valid_q(q, robot.tube_table, ENDS_TOLERANCE) == ok, q
        accepted += ok
    assert 0 < accepted < 3000
