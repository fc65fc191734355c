"""Cold solves of many unloaded configurations in one numba call: for each row, the first
stage of :func:`~ctrqp.mechanics.shooting.solve_shape` (damped Newton from ``y_u(0) = 0``,
the same kernel with the same arguments, so the same bits) and the Jacobi test of its
equilibrium (:func:`~ctrqp.mechanics.stability.jacobi_count`).

A row that this stage finishes with a stable equilibrium is what the cold solve returns; the
others (Newton did not converge, a singular ``B_u``, an unstable equilibrium) are left to
:func:`~ctrqp.mechanics.shooting.solve_shape`, whose later stages take over from there.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ctrqp.mechanics import core
from ctrqp.mechanics.shape import Shape
from ctrqp.mechanics.stability import MAX_PHASE_STEP, SAMPLES, jacobi_count, stability_of
from ctrqp.mechanics.stages import MAX_ITER, TOLERANCE, build
from ctrqp.mechanics.state import state_size

__all__ = ["cold_rows", "cold_shapes"]


@njit(cache=True)
def cold_rows(tp, qs, todo, max_step, tol, max_iter, samples, max_phase_step):
    """Newton from ``y_u(0) = 0`` (``max_iter`` iterations, 20 halvings, unloaded) and the
    Jacobi test of the rows ``todo`` of ``qs``. Returns per row ``done`` (converged on a
    stable equilibrium), ``y_u(0)``, residual, iterations, ``B_u``, the core's path (in
    ``paths[i, :rows[i]]``), RHS evaluations and ``det(B_u) (sum E I)^2``."""
    m, n = qs.shape[0], tp.shape[0]
    nu = n + 2
    longest = 1
    for i in range(m):
        if todo[i]:
            longest = max(longest, core.path_rows(tp, qs[i], max_step))
    w = np.zeros(6)
    done = np.zeros(m, np.bool_)
    yus = np.zeros((m, nu))
    residual = np.full(m, np.inf)
    iterations = np.zeros(m, np.int64)
    Bus = np.zeros((m, nu, nu))
    paths = np.zeros((m, longest, 1 + state_size(n)))
    rows = np.zeros(m, np.int64)
    evals = np.zeros(m, np.int64)
    dets = np.zeros(m)
    for i in range(m):
        if not todo[i]:
            continue
        try:
            yu, res, it, Bu, path, ev, ok = core.newton(tp, qs[i], w, np.zeros(nu), max_step,
                                                        tol, max_iter, 20)
        except Exception:  # a singular B_u in numba's LAPACK call
            continue
        if not ok:
            continue
        conjugate, negative, det, _, _, _, _ = jacobi_count(tp, qs[i], w, yu, max_step,
                                                            samples, max_phase_step)
        done[i] = conjugate + negative == 0
        yus[i], residual[i], iterations[i], Bus[i] = yu, res, it, Bu
        paths[i, :path.shape[0]] = path
        rows[i], evals[i], dets[i] = path.shape[0], ev, det
    return done, yus, residual, iterations, Bus, paths, rows, evals, dets


def cold_shapes(robot, qs: np.ndarray, todo: np.ndarray) -> list[Shape | None]:
    """For each row of ``qs`` (valid joint vectors where ``todo``), the :class:`Shape` of
    the cold unloaded solve when its first stage finds a stable equilibrium (equal to
    ``solve_shape(robot, q)``, its Jacobi test cached), else ``None``."""
    done, yus, res, its, Bus, paths, rows, evals, dets = cold_rows(
        robot.tube_table, np.ascontiguousarray(qs, dtype=np.float64), np.asarray(todo, bool),
        robot.max_step, TOLERANCE, MAX_ITER, SAMPLES, MAX_PHASE_STEP)
    out: list[Shape | None] = []
    w = np.zeros(6)
    for i in range(len(qs)):
        if not done[i]:
            out.append(None)
            continue
        packed = (yus[i], res[i], its[i], Bus[i], paths[i, :rows[i]], evals[i], True)
        shape = build(robot, np.array(qs[i], dtype=np.float64), w, packed, "newton")
        out.append(shape.with_test(stability_of(0, 0, float(dets[i]))))
    return out
