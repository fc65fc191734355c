"""Row status codes of a batch evaluation: every configuration of the input keeps its row,
and a row that has no value says why.

====  ===================  ==================================================================
code  name                 meaning
====  ===================  ==================================================================
0     ``ok``               an elastically stable equilibrium was found; every quantity is set
1     ``unstable``         the only equilibrium the cold solve found is elastically unstable
                           (:attr:`ctrqp.mechanics.Shape.stable` is false); every quantity is set
2     ``branch``           the warm start from the neighbour (``start="warm"``) landed on another
                           equilibrium than the cold solve; the row holds the cold solve's values
3     ``no_equilibrium``   the solve failed (:class:`~ctrqp.errors.ConvergenceError`);
                           ``residual`` is the best residual it reached, the quantities are NaN
4     ``outside``          the configuration lies outside the joint space (``robot.check_q(q,
                           strict=True)`` refuses it); nothing was solved, the quantities are NaN
5     ``invalid``          the joint vector or the wrench of the row has NaN / inf entries
6     ``quantity_failed``  the equilibrium was found but an index overflowed (the quantities
                           that failed are NaN, the others set)
7     ``not_run``          the run was interrupted before the row's chunk finished
====  ===================  ==================================================================

``converged`` is true exactly for the codes 0, 1, 2 and 6. A float quantity is NaN only in
rows whose status says so (3, 4, 5, 7, and the failed quantity of 6).
"""

from __future__ import annotations

import numpy as np

__all__ = ["BRANCH", "CONVERGED", "INVALID", "NOT_RUN", "NO_EQUILIBRIUM", "OK", "OUTSIDE",
           "QUANTITY_FAILED", "STATUS_NAMES", "UNSTABLE", "converged", "status_counts"]

OK = 0
UNSTABLE = 1
BRANCH = 2
NO_EQUILIBRIUM = 3
OUTSIDE = 4
INVALID = 5
QUANTITY_FAILED = 6
NOT_RUN = 7

STATUS_NAMES = ("ok", "unstable", "branch", "no_equilibrium", "outside", "invalid",
                "quantity_failed", "not_run")
"""The names of the codes, by code."""

CONVERGED = (OK, UNSTABLE, BRANCH, QUANTITY_FAILED)
"""The codes of rows with an equilibrium."""


def converged(status: np.ndarray) -> np.ndarray:
    """``converged`` of each row from its ``status`` code (bool array)."""
    return np.isin(np.asarray(status), CONVERGED)


def status_counts(status: np.ndarray) -> dict[str, int]:
    """``{name: rows}`` of the codes present in ``status``, in code order."""
    counts = np.bincount(np.asarray(status, dtype=np.int64), minlength=len(STATUS_NAMES))
    return {STATUS_NAMES[k]: int(c) for k, c in enumerate(counts) if c}
