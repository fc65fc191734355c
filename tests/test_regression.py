"""The shipped task files run exactly as recorded in ``tests/data/regression.json``.

A refactor must not change a number: every recorded array matches to ``ATOL`` (absolute, SI
units). A change that is meant to change a controller's numbers regenerates the file with
``python tests/regression.py`` and says so in its commit.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

try:
    from regression import DATA, FIELDS, capture
except ImportError:  # tests/ imported as a package
    from tests.regression import DATA, FIELDS, capture

ATOL = 1e-9
"""Tolerance of the comparison. The numba kernels are compiled for the host CPU, and its vector
width changes the rounding (on an AMD EPYC without AVX-512 the file recorded on an AVX-512
machine differs by up to 3e-11 after the closed loops amplify it); a change of a controller's
numbers is many orders larger."""

RECORDED = json.loads(DATA.read_text())
CASES = [(name, c) for name, runs in RECORDED.items() for c in runs]


@pytest.mark.filterwarnings("ignore::ctrqp.errors.UnstableEquilibriumWarning")  # stability.toml
@pytest.mark.parametrize(("name", "controller"), CASES, ids=[f"{n}-{c}" for n, c in CASES])
def test_shipped_file_runs_as_recorded(name, controller):
    expected = RECORDED[name][controller]
    got = capture(name, controller)
    assert got["steps"] == expected["steps"]
    assert got["completed"] == expected["completed"]
    for key in FIELDS:
        np.testing.assert_allclose(np.asarray(got[key], float), np.asarray(expected[key], float),
                                   rtol=0, atol=ATOL, err_msg=f"{name}/{controller}: {key}")
