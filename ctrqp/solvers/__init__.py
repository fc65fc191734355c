"""Redundancy-resolution solvers (paper Sections IV-V): RR, DLS, TSGP and the QP form.

Every solver has ``solve(kin, stack, dt) -> SolverResult``; the result behaves as the
``q-dot`` array and carries a report (active rows, residual, gain alpha, timings).

Example::

    qdot = TSGP().solve(kin, stack, dt=0.5)
    qdot = QP("proxqp").solve(kin, stack, dt=0.5)   # the same q-dot if nothing is active
    q = q + 0.5 * qdot                              # results act as arrays
"""

from ctrqp.solvers.base import Solver, TaskProblem, build_problem
from ctrqp.solvers.dls import DLS
from ctrqp.solvers.qp import DEFAULT_SETTINGS, PREFERRED_BACKENDS, QP, default_backend
from ctrqp.solvers.result import SolverResult
from ctrqp.solvers.rr import RR
from ctrqp.solvers.tsgp import TSGP

__all__ = [
    "DEFAULT_SETTINGS",
    "DLS",
    "PREFERRED_BACKENDS",
    "QP",
    "RR",
    "TSGP",
    "Solver",
    "SolverResult",
    "TaskProblem",
    "available_backends",
    "build_problem",
    "default_backend",
    "make_solver",
]


def available_backends() -> list[str]:
    """The installed qpsolvers backends (``qpsolvers.available_solvers``)."""
    import qpsolvers

    return list(qpsolvers.available_solvers)


def make_solver(spec: str, **options) -> Solver:
    """A solver from a short name: ``"rr"``, ``"dls"``, ``"tsgp"``, ``"qp"`` or
    ``"qp:<backend>"`` (keyword ``options`` go to the constructor)."""
    from ctrqp.errors import SolverNotAvailable

    key = str(spec).strip().lower()
    if key == "rr":
        return RR(**options)
    if key == "dls":
        return DLS(**options)
    if key == "tsgp":
        return TSGP(**options)
    if key == "qp":
        return QP(**options)
    if key.startswith("qp:"):
        return QP(key[3:], **options)
    raise SolverNotAvailable(f"unknown controller {spec!r}: use rr, dls, tsgp, qp or "
                             f"qp:<backend> with a backend in {available_backends()}")
