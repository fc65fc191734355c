"""The common result of every solver: q-dot plus a small report; usable as a NumPy array."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.lib.mixins import NDArrayOperatorsMixin

__all__ = ["SolverResult"]


@dataclass(frozen=True, eq=False)
class SolverResult(NDArrayOperatorsMixin):
    """Joint velocity ``qdot`` (2n,) and how it was obtained.

    Attributes
    ----------
    qdot:
        The joint velocity ``[alpha-dot_1, beta-dot_1, ...]`` (rad/s, m/s).
    solver:
        ``"rr"``, ``"dls"``, ``"tsgp"`` or ``"qp:<backend>"``.
    active:
        Names of the rows that hold with equality: every equality row, then (QP) the active
        inequalities and bounds, as ``"<task>:<row>"``.
    residual:
        ``||A qdot - b||_2`` over the equality rows (0 without rows; DLS trades it off).
    alpha:
        The null-space gain of the first objective (0.0 without objectives or for RR / DLS,
        which ignore them); ``alphas`` maps every objective's name to its gain.
    values:
        Each objective's index value ``mu`` at the current configuration.
    violated:
        Inequalities and bounds the answer violates (closed-form solvers ignore them).
    solve_time:
        Wall time of the whole ``solve`` call (s): rows, gradients and the solve.
    backend_time:
        Time of the numerical solve alone (s): the linear algebra, or the QP backend call.
    problem:
        The assembled :class:`ctrqp.solvers.TaskProblem`.
    info:
        Solver-specific extras (QP backend status, iterations, condition numbers, ...).

    The result behaves as the array ``qdot``: ``np.asarray(result)``, ``q + dt * result``,
    ``result[1]``, ``len(result)`` all work on ``qdot``.
    """

    qdot: np.ndarray
    solver: str
    active: tuple[str, ...] = ()
    residual: float = 0.0
    alpha: float = 0.0
    alphas: dict[str, float] = field(default_factory=dict)
    values: dict[str, float] = field(default_factory=dict)
    violated: tuple[str, ...] = ()
    solve_time: float = 0.0
    backend_time: float = 0.0
    problem: Any = field(default=None, repr=False)
    info: dict[str, Any] = field(default_factory=dict, repr=False)

    # ------------------------------------------------------------------ array behaviour
    def __array__(self, dtype=None, copy=None):
        arr = self.qdot if dtype is None else self.qdot.astype(dtype, copy=False)
        return arr.copy() if copy else arr

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        inputs = tuple(x.qdot if isinstance(x, SolverResult) else x for x in inputs)
        if "out" in kwargs:
            kwargs["out"] = tuple(x.qdot if isinstance(x, SolverResult) else x
                                  for x in kwargs["out"])
        return getattr(ufunc, method)(*inputs, **kwargs)

    def __len__(self) -> int:
        return len(self.qdot)

    def __getitem__(self, key):
        return self.qdot[key]

    def __iter__(self):
        return iter(self.qdot)

    @property
    def shape(self) -> tuple[int, ...]:
        return self.qdot.shape

    @property
    def dtype(self):
        return self.qdot.dtype

    @property
    def ndim(self) -> int:
        return self.qdot.ndim

    def tolist(self) -> list[float]:
        return self.qdot.tolist()

    def summary(self) -> str:
        """One line: solver, ``|qdot|``, residual, alpha, active rows, times."""
        return (f"{self.solver}: |qdot| = {np.linalg.norm(self.qdot):.3g}, residual = "
                f"{self.residual:.2e}, alpha = {self.alpha:.3g}, active = {list(self.active)}, "
                f"violated = {list(self.violated)}, solve = {1e3 * self.solve_time:.3f} ms "
                f"(backend {1e3 * self.backend_time:.3f} ms)")
