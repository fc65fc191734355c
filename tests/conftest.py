"""Fixtures shared by the test modules."""

from __future__ import annotations

import pytest

import ctrqp


@pytest.fixture(scope="session")
def robot():
    """The paper's three-tube robot (Table 2) at the default grid."""
    return ctrqp.paper_robot()


@pytest.fixture(scope="session")
def smooth_configs():
    """(alpha, gamma) configurations with overlapping curved sections whose exposed lengths
    avoid gamma_1 = 40 mm, gamma_2 = 50 mm, gamma_3 = 50 mm (the curved lengths): there a
    curvature transition meets a tube end and the forward map has a kink."""
    return [
        ([0.0, 2.0, -1.0], [0.063, 0.047, 0.041]),
        ([0.3, -1.2, 2.5], [0.052, 0.071, 0.058]),
        ([-2.0, 0.7, 0.4], [0.085, 0.033, 0.046]),
    ]
