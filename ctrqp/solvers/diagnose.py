"""Why a QP has no solution: an elastic (phase-one) linear program that names the conflict.

Every hard equality row, inequality row and finite bound gets a non-negative slack; the LP
minimises their sum, each scaled by ``1 + |rhs|``, with SciPy's HiGHS. The rows with a slack
left or a non-zero multiplier at its optimum cannot all hold together (the multipliers are a
Farkas certificate of the conflict); the L1 objective keeps that set small. Zero slack
everywhere means the problem is feasible and the backends failed on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize

from ctrqp.solvers.problem import TaskProblem

__all__ = ["Conflict", "conflict"]

SLACK_TOLERANCE = 1e-9
"""Scaled slack above which a row counts as part of the conflict."""


@dataclass(frozen=True)
class Conflict:
    """The rows and bounds (names) that conflict, by how much each misses in the cheapest
    repair (its own units; 0 for those that hold but take part in the conflict), and
    whether the elastic program found the problem feasible after all (``feasible``)."""

    names: tuple[str, ...]
    misses: tuple[float, ...]
    feasible: bool

    def __str__(self) -> str:
        if self.feasible:
            return "the problem is feasible (an elastic LP satisfies every row)"
        parts = [f"{nm} (misses by {m:.4g})" for nm, m in zip(self.names, self.misses,
                                                               strict=True)]
        return "conflicting rows and bounds: " + ", ".join(parts)


def _rows(problem: TaskProblem, equalities: tuple[np.ndarray, np.ndarray, tuple[str, ...]]):
    """All constraints as ``(C, d, names, is_equality)`` with ``C x (=|<=) d``."""
    A, b, eq_names = equalities
    C, d, names, eq = [A], [b], list(eq_names), [np.ones(len(b), dtype=bool)]
    if problem.G.shape[0]:
        C.append(problem.G)
        d.append(problem.h)
        names += list(problem.ineq_names)
        eq.append(np.zeros(len(problem.h), dtype=bool))
    eye = np.eye(problem.n)
    for bound, sign, bnames in ((problem.ub, 1.0, problem.ub_names),
                                (problem.lb, -1.0, problem.lb_names)):
        if bound is not None:
            k = np.flatnonzero(np.isfinite(bound))
            C.append(sign * eye[k])
            d.append(sign * bound[k])
            names += [bnames[j] for j in k]
            eq.append(np.zeros(len(k), dtype=bool))
    return np.vstack(C), np.concatenate(d), names, np.concatenate(eq)


def conflict(problem: TaskProblem, equalities=None) -> Conflict:
    """The conflict of ``problem``'s hard rows (or of ``equalities = (A, b, names)``) with its
    inequalities and bounds."""
    if equalities is None:
        equalities = (problem.A, problem.b, problem.eq_names)
    C, d, names, eq = _rows(problem, equalities)
    m, n = C.shape
    scale = 1.0 + np.abs(d)
    # variables: x (n, free), slack+ (m), slack- (equalities only, m)
    c = np.concatenate([np.zeros(n), 1.0 / scale, np.where(eq, 1.0 / scale, 0.0)])
    A_ub = np.hstack([C[~eq], -np.eye(m)[~eq], np.zeros((int((~eq).sum()), m))])
    A_eq = np.hstack([C[eq], -np.eye(m)[eq], np.eye(m)[eq]])
    bounds = [(None, None)] * n + [(0.0, None)] * m + [(0.0, None if e else 0.0) for e in eq]
    res = scipy.optimize.linprog(c, A_ub=A_ub if A_ub.shape[0] else None,
                                 b_ub=d[~eq] if A_ub.shape[0] else None,
                                 A_eq=A_eq if A_eq.shape[0] else None,
                                 b_eq=d[eq] if A_eq.shape[0] else None, bounds=bounds,
                                 method="highs")
    if res.status != 0:
        return Conflict(tuple(names), tuple(np.full(m, np.nan)), False)
    slack = res.x[n:n + m] + res.x[n + m:]
    if not np.any(slack / scale > SLACK_TOLERANCE):
        return Conflict((), (), feasible=True)
    # the rows with a non-zero multiplier certify the conflict (a Farkas certificate)
    dual = np.zeros(m)
    if A_ub.shape[0]:
        dual[~eq] = res.ineqlin.marginals
    if A_eq.shape[0]:
        dual[eq] = res.eqlin.marginals
    involved = np.flatnonzero((np.abs(dual) * scale > SLACK_TOLERANCE)
                              | (slack / scale > SLACK_TOLERANCE))
    return Conflict(tuple(names[k] for k in involved),
                    tuple(float(slack[k]) for k in involved), feasible=False)
