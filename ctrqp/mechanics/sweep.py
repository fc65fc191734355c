"""Many rows of configurations solved in one numba call, each exactly as
:func:`~ctrqp.mechanics.shooting.solve_shape` would (the same kernels with the same
arguments, so the same bits), where its first stages find a stable equilibrium:

* cold and unloaded (:func:`cold_shapes`): damped Newton from the solution of the problem
  reduced to torsion (:func:`ctrqp.mechanics.torsion.start`);
* warm from the previous row (:func:`warm_shapes`, as ``solve_shape(..., guess=previous)``):
  unloaded, Newton from the reduced problem's solution near its ``y_u(0)``; loaded, chord
  iterations with the previous row's ``B_u``, then Newton from their best iterate; each row
  the guess of the next;

then the Jacobi test of the equilibrium (:func:`~ctrqp.mechanics.conjugate.jacobi_count`, from
the fields of Newton's last integration where Newton finished). Cold rows whose kinematics
follow seed their first integration along every input: where Newton accepts the start as it
is (the usual case, see :mod:`ctrqp.mechanics.torsion`), that integration is also the
kinematics' first pass.
Cold rows these stages do not finish (no convergence, a singular matrix) are left to
:func:`~ctrqp.mechanics.shooting.solve_shape`, and an unstable equilibrium to its stage 8
(:func:`~ctrqp.mechanics.shooting.stable_search`); warm runs end at such rows.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ctrqp.mechanics import core, torsion
from ctrqp.mechanics.conjugate import MAX_PHASE_STEP, jacobi_count, jacobi_count_at
from ctrqp.mechanics.shape import Shape
from ctrqp.mechanics.stability import stability_of
from ctrqp.mechanics.stages import (
    CHORD_ITER,
    MAX_ITER,
    STEP_ITER,
    TOLERANCE,
    WARM_HALVINGS,
    build,
)
from ctrqp.mechanics.state import state_size

__all__ = ["cold_rows", "cold_shapes", "warm_rows", "warm_shapes"]

METHODS = ("chord", "newton")
"""The solve methods of the rows, by the codes of :func:`warm_rows`."""


@njit(cache=True)
def _store(tp, qs, ws, todo, max_step):
    """Room for the results of the rows ``todo`` under the wrenches ``ws``: ``(y_u(0),
    residual, iterations, B_u, paths, path rows, RHS evaluations, det(B_u) (sum E I)^2, method
    code, Jacobi counts (conjugate points, negative end))``."""
    m, n = qs.shape[0], tp.shape[0]
    longest = 1
    for i in range(m):
        if todo[i]:
            longest = max(longest, core.path_rows(tp, qs[i], ws[i], max_step))
    return (np.zeros((m, n + 2)), np.full(m, np.inf), np.zeros(m, np.int64),
            np.zeros((m, n + 2, n + 2)), np.zeros((m, longest, 1 + state_size(n))),
            np.zeros(m, np.int64), np.zeros(m, np.int64), np.zeros(m), np.zeros(m, np.int64),
            np.zeros((m, 2), np.int64))


@njit(cache=True)
def _keep(store, i, q, w, res, max_step, max_phase_step, tp, method, column):
    """Test the converged packed result ``res`` of row ``i`` (with the Jacobi fields at its
    grid nodes, columns from ``column``, where ``nodes`` has rows), store it; whether
    stable."""
    yu, residual, iterations, Bu, path, evals, nodes = res
    if nodes.shape[0] > 0:
        conjugate, negative, det, _, _, _, _ = jacobi_count_at(
            tp, q, w, yu, max_step, max_phase_step, np.ascontiguousarray(path[:, 0]), nodes,
            column, Bu)
    else:
        conjugate, negative, det, _, _, _, _ = jacobi_count(tp, q, w, yu, max_step, 0,
                                                            max_phase_step)
    yus, residuals, its, Bus, paths, rows, evs, dets, methods, counts = store
    yus[i], residuals[i], its[i], Bus[i] = yu, residual, iterations, Bu
    paths[i, :path.shape[0]] = path
    rows[i], evs[i], dets[i], methods[i] = path.shape[0], evals, det, method
    counts[i, 0], counts[i, 1] = conjugate, negative
    return conjugate + negative == 0


@njit(cache=True)
def _first_pass_at(tp, q, w, yu, max_step, tol):
    """One integration at ``yu`` seeded along every input ``[q, w, y_u(0)]`` (the kinematics'
    first pass): ``(converged there, packed result as Newton's without an iteration, Jacobi
    field column, tip jets, boundary jets)``."""
    m = q.shape[0] + 6
    S1 = np.eye(m + yu.shape[0])
    Y, b, _, path, evals, nodes = core.evaluate_nodes(tp, q, w, yu, S1, 0, np.zeros(0),
                                                      max_step, True)
    _, B, norm, _ = core.residual_norms(b)
    Bu = np.ascontiguousarray(B[:, m:])
    return norm <= tol, (yu, norm, 0, Bu, path, evals, nodes), 1 + m, Y, b


@njit(cache=True)
def cold_rows(tp, qs, todo, max_step, tol, max_iter, max_phase_step, first):
    """Newton from :func:`~ctrqp.mechanics.torsion.start` (``max_iter`` iterations, 20
    halvings, unloaded) and the Jacobi test of the rows ``todo`` of ``qs``: ``(converged,
    store, tip jets, boundary jets, kept)``, ``converged`` the rows stored (stable or not: the
    counts of the store, see :func:`_store`). With ``first``, the first integration is seeded
    along every input; where Newton accepts its start without an iteration, its jets are the
    kinematics' first pass (``kept``)."""
    m, n = qs.shape[0], tp.shape[0]
    store = _store(tp, qs, np.zeros((m, 6)), todo, max_step)  # unloaded
    w = np.zeros(6)
    done = np.zeros(m, np.bool_)
    nx = qs.shape[1] + 6 + n + 2
    rows = m if first else 0
    tips = np.zeros((rows, state_size(n), 1 + nx))
    bounds = np.zeros((rows, n + 2, 1 + nx))
    kept = np.zeros(m, np.bool_)
    for i in range(m):
        if not todo[i]:
            continue
        start = torsion.start(tp, qs[i], max_step, tol, max_iter, 20)
        if first:
            ok, res, column, Y, b = _first_pass_at(tp, qs[i], w, start, max_step, tol)
            if ok:
                _keep(store, i, qs[i], w, res, max_step, max_phase_step, tp, 1, column)
                tips[i], bounds[i], kept[i], done[i] = Y, b, True, True
                continue
        try:
            yu, r, it, Bu, path, ev, ok, nodes = core.newton(tp, qs[i], w, start, max_step, tol,
                                                             max_iter, 20)
        except Exception:  # a singular B_u in numba's LAPACK call
            continue
        if ok:
            _keep(store, i, qs[i], w, (yu, r, it, Bu, path, ev, nodes), max_step,
                  max_phase_step, tp, 1, 1)
            done[i] = True
    return done, store, tips, bounds, kept


@njit(cache=True)
def _warm(tp, q, w, yu, B, max_step, tol, chord_iter, max_iter):
    """A warm start from ``(yu, B)`` as ``solve_shape(..., guess=previous, fallbacks=False)``
    makes it before its Jacobi test: unloaded, Newton from the reduced problem's solution
    :func:`~ctrqp.mechanics.torsion.warm_start` near ``yu`` (as
    :func:`~ctrqp.mechanics.stages.reduced_start`; usually accepted without an iteration, its
    integration keeps the fields the test reads); loaded, chord iterations, else Newton from
    their best iterate (from ``yu`` where ``B`` is singular): ``(method code or -1, y_u(0),
    residual, iterations, matrix kept, path, evaluations, Jacobi fields at the nodes (Newton;
    none after chord iterations))``."""
    NS = state_size(tp.shape[0])
    none = np.zeros((0, NS, tp.shape[0] + 3))
    start = yu
    if not np.any(w != 0.0):
        yu = start = torsion.warm_start(tp, q, yu, max_step, tol, STEP_ITER, WARM_HALVINGS)
    else:
        try:
            yc, rc, itc, pc, evc, ok = core.chord(tp, q, w, yu, B, max_step, tol, chord_iter)
            if ok:
                return 0, yc, rc, itc, B, pc, evc, none
            start = yc
        except Exception:  # a singular B
            pass
    try:
        yn, rn, itn, Bn, pn, evn, ok, nodes = core.newton(tp, q, w, start, max_step, tol,
                                                          max_iter, 20)
        if ok:
            return 1, yn, rn, itn, Bn, pn, evn, nodes
    except Exception:
        pass
    return -1, yu, np.inf, 0, B, np.zeros((1, 1 + NS)), 0, none


@njit(cache=True)
def warm_rows(tp, qs, ws, stops, yu, B, max_step, tol, chord_iter, max_iter, max_phase_step):
    """Rows ``0, 1, ...`` of ``qs`` under ``ws``, each warm-started from the one before (row 0
    from ``(yu, B)``), up to the first row that is in ``stops``, repeats the row before, or
    does not converge on a stable equilibrium: ``(rows done, store)`` (:func:`_store`,
    methods ``0`` chord, ``1`` Newton)."""
    m = qs.shape[0]
    store = _store(tp, qs, ws, ~stops, max_step)
    for i in range(m):
        if stops[i] or (i > 0 and np.all(qs[i] == qs[i - 1]) and np.all(ws[i] == ws[i - 1])):
            return i, store
        method, yu, r, it, B, path, ev, nodes = _warm(tp, qs[i], ws[i], yu, B, max_step, tol,
                                                      chord_iter, max_iter)
        if method < 0 or not _keep(store, i, qs[i], ws[i], (yu, r, it, B, path, ev, nodes),
                                   max_step, max_phase_step, tp, method, 1):
            return i, store
    return m, store


def _shapes(robot, qs, ws, done, store) -> list[Shape | None]:
    """The shapes of the rows ``done`` of a store, their Jacobi tests cached; else ``None``."""
    yus, res, its, Bus, paths, rows, evals, dets, methods, counts = store
    out: list[Shape | None] = []
    for i in range(len(done)):
        if not done[i]:
            out.append(None)
            continue
        packed = (yus[i], res[i], its[i], Bus[i], paths[i, :rows[i]], evals[i], True, None)
        shape = build(robot, np.array(qs[i], dtype=np.float64), np.array(ws[i], dtype=np.float64),
                      packed, METHODS[methods[i]])
        out.append(shape.with_test(stability_of(int(counts[i, 0]), int(counts[i, 1]),
                                                float(dets[i]))))
    return out


def cold_shapes(robot, qs: np.ndarray, todo: np.ndarray,
                first: bool = False) -> list[Shape | None]:
    """For each row of ``qs`` (valid joint vectors where ``todo``), the :class:`Shape` that
    the first stage of a cold unloaded solve finds, else ``None``: equal to
    ``solve_shape(robot, q)`` where it is stable, and to ``solve_shape(robot, q,
    prefer_stable=False)`` where it is not (from which
    :func:`~ctrqp.mechanics.shooting.stable_search` goes on). With ``first`` (the rows'
    kinematics follow), a shape whose start Newton accepted keeps that integration as the
    kinematics' first pass (:meth:`Shape.with_first_pass`)."""
    qs = np.ascontiguousarray(qs, dtype=np.float64)
    done, store, tips, bounds, kept = cold_rows(robot.tube_table, qs, np.asarray(todo, bool),
                                                robot.max_step, TOLERANCE, MAX_ITER,
                                                MAX_PHASE_STEP, first)
    shapes = _shapes(robot, qs, np.zeros((len(qs), 6)), done, store)
    evals = store[6]
    for i, shape in enumerate(shapes):
        if shape is not None and kept[i]:
            shape.with_first_pass(tips[i], bounds[i], int(evals[i]))
    return shapes


def warm_shapes(robot, qs: np.ndarray, ws: np.ndarray, stops: np.ndarray,
                guess: Shape) -> list[Shape]:
    """The shapes of the first rows of ``qs`` under ``ws`` warm-started one from the other
    (the first from ``guess``), each equal to ``solve_shape(robot, q, w, guess=previous,
    fallbacks=False)`` and kept only when chord or Newton iterations found a stable
    equilibrium; they end before the first row that is in ``stops`` (valid rows only), has a
    tip moment (a load the test counts only in SciPy), or that those stages do not finish."""
    qs = np.ascontiguousarray(qs, dtype=np.float64)
    ws = np.ascontiguousarray(ws, dtype=np.float64)
    if np.array_equal(guess.q, qs[0]) and np.array_equal(guess.wrench, ws[0]):
        return []  # the guess itself (solve_shape returns it)
    stops = np.asarray(stops, bool) | np.any(ws[:, 3:] != 0.0, axis=1)  # tested conservative
    start = guess.predicted_y_u0(qs[0], ws[0]) if np.any(ws[0] != 0.0) else guess.y_u0
    count, store = warm_rows(robot.tube_table, qs, ws, stops, start,
                             np.ascontiguousarray(guess.warm_matrix), robot.max_step,
                             TOLERANCE, CHORD_ITER, MAX_ITER, MAX_PHASE_STEP)
    done = np.arange(len(qs)) < count
    return [s for s in _shapes(robot, qs[:count], ws[:count], done[:count], store)
            if s is not None]
