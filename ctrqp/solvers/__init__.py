"""Redundancy-resolution solvers (paper Sections IV-V): RR, DLS, TSGP and the QP form.

Every solver has ``solve(configuration or kinematics, stack, dt) -> SolverResult``; the result
behaves as the ``q-dot`` array and carries a report (active rows, residual, gain alpha,
timings). Solvers are registered by name (:mod:`ctrqp.solvers.registry`) for
:func:`make_solver`, task files and the command line.

Example::

    qdot = TSGP().solve(cfg, stack, dt=0.5)
    qdot = QP("proxqp").solve(cfg, stack, dt=0.5)   # the same q-dot if nothing is active
    cfg = cfg.integrate(qdot, 0.5)                 # results act as arrays
"""

import qpsolvers

from ctrqp.solvers.base import Solver
from ctrqp.solvers.dls import DLS
from ctrqp.solvers.problem import TaskProblem, build_problem
from ctrqp.solvers.qp import DEFAULT_SETTINGS, PREFERRED_BACKENDS, QP, default_backend
from ctrqp.solvers.registry import SOLVERS, make_solver, parse_spec, solver_options
from ctrqp.solvers.result import SolverResult
from ctrqp.solvers.rr import RR
from ctrqp.solvers.tsgp import TSGP

__all__ = [
    "DEFAULT_SETTINGS",
    "DLS",
    "PREFERRED_BACKENDS",
    "QP",
    "RR",
    "SOLVERS",
    "TSGP",
    "Solver",
    "SolverResult",
    "TaskProblem",
    "available_backends",
    "build_problem",
    "default_backend",
    "make_solver",
    "parse_spec",
    "solver_options",
]


def available_backends() -> list[str]:
    """The installed qpsolvers backends (``qpsolvers.available_solvers``)."""
    return list(qpsolvers.available_solvers)
