"""The solver base class: ``solve(configuration or kinematics, stack, dt) -> SolverResult``."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ctrqp.configuration import Configuration
from ctrqp.derivatives import Kinematics
from ctrqp.errors import (
    ConfigurationError,
    NoSolutionFound,
    SolverNotAvailable,
    TaskDefinitionError,
)
from ctrqp.solvers.problem import TaskProblem, build_problem
from ctrqp.solvers.result import SolverResult
from ctrqp.tasks import stack_kinematics
from ctrqp.tasks.base import Task

__all__ = ["STEP_CHECK", "Solver"]

STEP_CHECK = 1e-4
"""Default tolerance (m) of the step check of TSGP and the QP (:attr:`Solver.step_check`):
the largest distance between the tip a step reaches and its first-order prediction."""


class Solver:
    """Base class: ``solve(kin, stack, dt) -> SolverResult``.

    Subclasses implement ``_solve(problem) -> (qdot, alphas, backend_time, info)``, set
    ``name`` and register themselves (:func:`ctrqp.solvers.registry.register_solver`).
    """

    name = "solver"
    soft_rows: bool = False
    """Whether the solver honours soft rows (``soft=True`` tasks)."""
    priorities: bool = False
    """Whether the solver resolves several priority levels."""
    step_check: float | None = None
    """Tolerance (m) of the control loop's step check for this solver
    (:func:`ctrqp.control.control_step`), ``None``: one iteration per point, unchecked (the
    paper's protocol)."""

    @classmethod
    def from_spec(cls, argument: str, **options: Any) -> Solver:
        """The solver of the spec ``"<name>:<argument>"`` (see
        :func:`ctrqp.solvers.make_solver`); solvers without an argument refuse one."""
        if argument:
            raise SolverNotAvailable(f"{cls.name} takes no ':{argument}' argument")
        return cls(**options)

    def solve(self, state: Configuration | Kinematics, stack: Sequence[Task],
              dt: float) -> SolverResult:
        """Joint velocity for ``stack`` over a step ``dt`` (s) at ``state``: a
        :class:`~ctrqp.configuration.Configuration` (the kinematics the stack needs are
        computed, or taken from its cache) or already computed
        :class:`~ctrqp.derivatives.Kinematics` (or a stand-in with the attributes the
        stack's tasks read, e.g. for synthetic problems)."""
        start = time.perf_counter()
        if isinstance(state, Configuration):
            kin = stack_kinematics(state, stack)
        elif hasattr(state, "q"):  # Kinematics, or a stand-in with what the tasks read
            kin = state
        else:
            raise ConfigurationError(f"{self.name}: solve() needs a Configuration or "
                                     f"Kinematics, got {type(state).__name__}")
        problem = build_problem(kin, stack, dt)
        self._check_rows(problem)
        qdot, alphas, backend_time, info = self._solve(problem)
        qdot = np.asarray(qdot, dtype=np.float64)
        if qdot.shape != (problem.n,) or not np.isfinite(qdot).all():
            raise NoSolutionFound(f"{self.name} produced a non-finite joint velocity {qdot}",
                                  problem=problem.as_dict())
        active = problem.eq_names + self._active_inequalities(problem, qdot)
        first = problem.objectives[0].name if problem.objectives else None
        return SolverResult(
            qdot=qdot, solver=self.name, active=active, residual=problem.residual(qdot),
            alpha=float(alphas.get(first, 0.0)) if first is not None else 0.0,
            alphas=dict(alphas), values={o.name: float(o.value) for o in problem.objectives},
            violated=problem.violations(qdot), solve_time=time.perf_counter() - start,
            backend_time=backend_time, problem=problem, info=info)

    def _check_rows(self, problem: TaskProblem) -> None:
        """Refuse soft rows or priority levels the solver cannot honour, naming who can."""
        soft, levels = problem.has_soft_rows, problem.has_levels
        if (soft and not self.soft_rows) or (levels and not self.priorities):
            what = "soft rows" if soft and not self.soft_rows else "several priority levels"
            raise TaskDefinitionError(
                f"{self.name} takes hard rows of one priority level; the stack has {what}: "
                "use the QP solver (ctrqp.solvers.QP), which honours both"
                + ("" if levels else " (or DLS, which weighs soft rows by their cost)"))

    def _active_inequalities(self, problem: TaskProblem, qdot: np.ndarray) -> tuple[str, ...]:
        return ()

    def _solve(self, problem: TaskProblem):  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
