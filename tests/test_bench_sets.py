"""The honest benchmark sets (issue 12): overlap and load fractions, realistic warm starts."""

from __future__ import annotations

import numpy as np
import pytest

import ctrqp
from ctrqp.bench import sets

ROBOT = ctrqp.paper_robot()


def test_overlap_of_curved_sections():
    # exposed 60/60/60 mm: each tube's 40-50 mm curved section lies in its own exposed part
    assert not sets.overlapping(ROBOT, ROBOT.q_from([0.0, 0.0, 0.0], [0.06, 0.06, 0.06]))
    # tube 1 barely out of tube 2: their curved sections overlap
    assert sets.overlapping(ROBOT, ROBOT.q_from([0.0, 0.0, 0.0], [0.01, 0.06, 0.06]))


@pytest.fixture(scope="module")
def honest():
    return sets.honest_cases(ROBOT, 12, 3)


def test_honest_set_fractions(honest):
    f = sets.fractions(honest)
    assert f["overlap"] >= sets.OVERLAP_FRACTION
    assert f["loaded"] == 0.5
    assert [c.loaded for c in honest] == [k % 2 == 1 for k in range(12)]
    assert all(c.overlap == sets.overlapping(ROBOT, c.q) for c in honest)
    assert f"{100 * f['overlap']:.0f} % with overlapping" in sets.describe(honest)


def test_honest_warm_start_is_one_control_step(honest):
    steps = np.array([c.q - c.previous for c in honest])
    rot, trans = sets.VELOCITY_LIMITS
    assert np.all(np.abs(steps[:, 0::2]) <= rot * sets.DT)
    assert np.all(np.abs(steps[:, 1::2]) <= trans * sets.DT)
    # not a symmetry shift: the joints move by different amounts
    assert np.all(np.ptp(steps[:, 0::2], axis=1) > 0.0)
    for c in honest:
        ROBOT.check_q(c.q, strict=True)
        ROBOT.check_q(c.previous, strict=True)


def test_sets_are_deterministic(honest):
    again = sets.honest_cases(ROBOT, 12, 3)
    assert all(np.array_equal(a.q, b.q) and np.array_equal(a.wrench, b.wrench)
               for a, b in zip(honest, again, strict=True))


def test_legacy_set_keeps_the_symmetric_neighbour():
    cases = sets.legacy_cases(ROBOT, 4, 0, loaded=True)
    assert all(np.array_equal(c.previous, c.q + sets.NEIGHBOUR) for c in cases)
    assert sets.fractions(cases)["loaded"] == 0.5
