"""Robust shooting for the Cosserat-rod BVP (eqs. compact_odes .. boundary_definition).

Strategy, cheapest first; each stage stops as soon as the scaled boundary residual (1/m,
see :func:`ctrqp.mechanics.core.boundary`) is at most ``TOLERANCE``:

0. from a previous :class:`Shape`: chord iterations with its boundary Jacobian and
   value-only integrations (several times cheaper), while they converge fast; unloaded,
   from the solution of the problem reduced to torsion by Newton from the previous shape's
   torsions (:func:`~ctrqp.mechanics.stages.reduced_start`), usually accepted at once: by
   the chord iterations, or where the Jacobi test follows (``check_stability``) by Newton,
   whose first-order integration keeps the fields the test reads; loaded, from the tangent
   predictor with the exact ``B_u`` where the previous shape's kinematics were computed
   (:meth:`Shape.predicted_y_u0`, :attr:`Shape.warm_matrix`);
1. damped Newton with the exact residual Jacobian ``B_u`` (first-order jets) and a
   backtracking line search, from ``guess`` (a previous :class:`Shape` or ``y_u0``: the
   warm start follows the equilibrium branch it is given; after stage 0, from its iterate of
   least residual) or, cold and unloaded, from the
   solution of the problem reduced to torsion (:mod:`ctrqp.mechanics.torsion`: zero base
   moment, the base torsions of the unloaded equilibrium; ``y_u0 = 0`` where nothing twists
   or that reduced Newton fails -- deterministic), which Newton usually accepts without an
   iteration;
2. load continuation (first for a cold loaded solve): solve unloaded from the same start,
   then apply the wrench in adaptive increments (grown while Newton corrects them quickly),
   the first predicted from global equilibrium (``m(0) = L + p_tip x F``), the next ones by
   the secant through the last two equilibria, each corrected by Newton; while the branch is
   stable, an increment that lands on an unstable equilibrium (a jump to another branch) is
   refused and halved (:func:`~ctrqp.mechanics.stages.ramp`);
3. Newton from a deterministic sweep of base torsions around the (load-)predicted start:
   near elastic instabilities Newton from zero can stall, and under load the branch
   followed from the unloaded shape can end at a fold (snap-through) before the full load
   while another equilibrium exists;
4. SciPy ``root(method="hybr")`` with the exact Jacobian;
5. under load, continuation through folds (snap-through, :mod:`ctrqp.mechanics.folds`):
   where the load continuation of stage 2 stalls at a fold of its branch (a singular
   ``B_u``), Newton restarts slightly beyond it from the fold state displaced along the
   critical mode (the singular vector of ``B_u``; first in the direction the state was
   moving), preferring a stable landing, and the continuation goes on from there, up to
   ``MAX_SNAPS`` folds. This is the equilibrium that the robot reaches when the load is
   applied slowly;
6. after a warm start: the cold solve (stages 1-7 from ``y_u0 = 0``; method
   ``"cold-fallback"``: the warm start's branch is lost);
7. cold: Newton from the ``MULTISTART`` quasi-random starts of a Halton sequence in the box
   ``MULTISTART_BOX`` (a short line search, then a full one where the first pass came
   close), the first stable equilibrium found, else the first found;
8. a cold solve that found an unstable equilibrium looks for a stable one: unloaded, first
   in the problem reduced to torsion (its Newton from the torsion sweep around it, the
   stable solutions by its Jacobi test, :mod:`ctrqp.mechanics.unloaded`), then Newton from
   the torsion sweep around it and from the starts of stage 7; the first stable equilibrium
   (method ``"stable-search"``), else the unstable one (with the warning).

Stages 5-7 run only where stages 0-4 fail, and stage 8 only where they found an unstable
equilibrium, so every stable equilibrium those find is unchanged.

If none converges, :class:`~ctrqp.errors.ConvergenceError` carries the smallest finite residual
reached under the full load and the number of starts tried. A NaN residual is never taken as
converged. A solved equilibrium that is elastically unstable (:attr:`Shape.stable`) raises an
:class:`~ctrqp.errors.UnstableEquilibriumWarning`.

:func:`find_equilibria` runs every start of a deterministic multi-start and returns each
distinct equilibrium found, stable ones first.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np

from ctrqp.errors import ConfigurationError, ConvergenceError, UnstableEquilibriumWarning
from ctrqp.mechanics.conjugate import MAX_PHASE_STEP
from ctrqp.mechanics.folds import (
    MAX_SNAPS,
    MULTISTART,
    beyond_fold,
    multistart,
    multistart_starts,
    snap_through,
)
from ctrqp.mechanics.loads import warn_compressive_load
from ctrqp.mechanics.shape import Shape
from ctrqp.mechanics.stages import (
    MAX_ITER,
    STEP_ITER,
    TOLERANCE,
    Search,
    build,
    check_wrench,
    chord,
    cold_start,
    continuation,
    converged,
    initial_guess,
    newton,
    ramp,
    reduced_start,
    restart_starts,
    restarts,
    scipy_root,
    unknown_scale,
)
from ctrqp.mechanics.unloaded import stable_sweep

__all__ = ["TOLERANCE", "check_wrench", "find_equilibria", "solve_shape", "stable_search"]

def _solve(robot, q, w, guess, search, *, fallbacks: bool = True,
           prefer_stable: bool = True, start: np.ndarray | None = None,
           tested: bool = False) -> Shape:
    """Stages 0-7 (see the module notes; without ``fallbacks`` only 0-4: the solver as it was
    before stages 5-7) for validated inputs. ``tested``: the Jacobi test follows, so an
    unloaded warm start accepts the reduced start by Newton, whose first-order integration
    keeps the fields the test reads (the same shape as the chord's value-only integration
    gives, bit for bit, without the test's own integration); where that Newton fails, the
    stages after 1 follow, as after a failed stage 1."""
    yu = initial_guess(robot, guess) if start is None else start
    loaded = bool(np.any(w != 0.0))
    if isinstance(guess, Shape) and not loaded:
        yu = reduced_start(robot, q, yu)
    elif isinstance(guess, Shape) and start is None:
        yu = guess.predicted_y_u0(q, w)
    unloaded_start = yu if guess is not None else cold_start(robot, q)
    res = stall = None
    method = "chord"
    stage_one = True
    if isinstance(guess, Shape):
        search.starts += 1
        if tested and not loaded:  # stage 1 itself, from the reduced start
            method, stage_one = "newton", False
            res = search.record(newton(robot, q, w, yu))
        else:
            res = search.record(chord(robot, q, w, yu, guess.warm_matrix))
    if not converged(res):
        method = "newton"
    if stage_one and not converged(res) and (guess is not None or not loaded):
        res = search.newton(robot, q, w, unloaded_start if res is None else res[0])
    if not converged(res) and loaded:
        method = "continuation"
        res, stall = continuation(robot, q, w, unloaded_start, search)
    if not converged(res):
        method = "restarts"
        res = restarts(robot, q, w, yu, search)
    if not converged(res):
        method = "scipy-root"
        res = scipy_root(robot, q, w, yu, search)
    if not converged(res) and loaded and fallbacks:
        method = "snap-through"
        res = snap_through(robot, q, w, yu, stall, search)
    if not converged(res) and guess is not None and fallbacks:  # stage 6: the cold solve
        return dataclasses.replace(_solve(robot, q, w, None, search), method="cold-fallback")
    if not converged(res) and fallbacks:
        method = "multistart"
        res = multistart(robot, q, w, search)
    if not converged(res):
        raise _failure(q, w, search)
    shape = build(robot, q, w, res, method, search.test_of(res))
    if guess is None and fallbacks and prefer_stable and not shape.stable:
        return _prefer_stable(robot, q, w, shape, search)
    return shape


def _prefer_stable(robot, q, w, shape: Shape, search) -> Shape:
    """Stage 8, for a cold solve that found an unstable equilibrium: unloaded, first the
    reduced problem's sweep around it (:func:`~ctrqp.mechanics.unloaded.stable_sweep`; its
    stable solution, which the full Newton accepts); then Newton from the torsion sweep
    around it and from the multi-start's starts; the first stable equilibrium found (method
    ``"stable-search"``), else ``shape``."""
    if not np.any(w != 0.0):
        uz, found, _, _ = stable_sweep(robot.tube_table, q, shape.y_u0[:robot.n].copy(),
                                       robot.max_step, TOLERANCE, MAX_ITER, 8, MAX_PHASE_STEP)
        res = search.newton(robot, q, w, np.r_[uz, 0.0, 0.0], MAX_ITER, 8) if found else None
        if converged(res):
            reduced = build(robot, q, w, res, "stable-search")
            if reduced.stable:
                return reduced
    starts = (*restart_starts(robot, q, w, shape.y_u0), *multistart_starts(robot, MULTISTART))
    for start in starts:
        res = search.newton(robot, q, w, start, MAX_ITER, 8)
        if converged(res):
            found = build(robot, q, w, res, "stable-search")
            if found.stable:
                return found
    return shape


def stable_search(robot, q, wrench, shape: Shape) -> Shape:
    """Stage 8 of a cold solve from its unstable first equilibrium ``shape`` (what
    ``solve_shape(robot, q, wrench, prefer_stable=False)`` returns): the shape that
    ``solve_shape(robot, q, wrench)`` returns, for a caller that found ``shape`` itself (a
    batch's cold rows)."""
    return _prefer_stable(robot, robot.check_q(q), check_wrench(wrench), shape, Search())


def _failure(q, w, search) -> ConvergenceError:
    load = ("" if math.isnan(search.load) or search.load >= 1.0 else
            f"; the load continuation reached {search.load:.3g} of the wrench")
    best = (f"best finite scaled boundary residual {search.best:.3g} 1/m (tolerance "
            f"{TOLERANCE:g})" if math.isfinite(search.best) else
            "no finite boundary residual under the full wrench (every integration diverged)")
    return ConvergenceError(
        f"no equilibrium found for q = {np.array2string(q, precision=6)}, wrench = "
        f"{np.array2string(w, precision=6)}: {best} after {search.starts} starts of "
        f"Newton, load continuation, restarts, SciPy root, snap-through and quasi-random "
        f"multi-start{load}",
        residual=search.best, starts=search.starts, load=search.load, q=q, wrench=w)


def solve_shape(robot, q, wrench=None, *, guess=None, check_stability: bool = True,
                fallbacks: bool = True, prefer_stable: bool = True,
                start: np.ndarray | None = None) -> Shape:
    """Solve the BVP for joints ``q`` and tip wrench ``[F, L]``; see the module docstring.

    A compressive tip force far beyond the Euler load of the extended robot raises a
    :class:`~ctrqp.errors.CompressiveLoadWarning`. With ``check_stability`` (default) an
    elastically unstable solution raises an
    :class:`~ctrqp.errors.UnstableEquilibriumWarning` (the test costs about one Newton
    iteration and is cached on the shape). ``fallbacks=False`` stops after stage 4 (the
    solver without the snap-through, cold and multi-start fallbacks, for comparisons).
    ``prefer_stable=False`` returns the first equilibrium a cold solve finds, stable or not
    (no stage 8). ``start`` (with a :class:`Shape` guess): the ``y_u(0)`` that stages 0-4
    start from in place of ``guess.y_u0`` (a predictor along the branch, as
    :meth:`Configuration.predicted <ctrqp.configuration.Configuration.predicted>` makes),
    with the guess's boundary Jacobian.
    """
    q = robot.check_q(q)
    w = check_wrench(wrench)
    if start is not None:
        if not isinstance(guess, Shape):
            raise ConfigurationError("start needs a Shape guess (the branch it predicts)")
        start = np.asarray(start, dtype=np.float64)
        if start.shape != guess.y_u0.shape or not np.all(np.isfinite(start)):
            raise ConfigurationError(f"start must be {guess.y_u0.size} finite numbers, got "
                                     f"{start!r}")
    if (isinstance(guess, Shape) and guess.robot == robot and np.array_equal(guess.q, q)
            and np.array_equal(guess.wrench, w)):
        return guess  # the same problem: its solution
    shape = _solve(robot, q, w, guess, Search(), fallbacks=fallbacks,
                   prefer_stable=prefer_stable, start=start, tested=check_stability)
    warn_compressive_load(shape)
    if check_stability and not shape.stable:
        test = shape.jacobi_test
        warnings.warn(UnstableEquilibriumWarning(
            f"the equilibrium at q = {np.array2string(q, precision=6)}, wrench = "
            f"{np.array2string(w, precision=6)} is elastically unstable: {test.index} "
            f"negative eigenvalue(s) of the second variation, stability {test.value:.3g}"),
            stacklevel=3)
    return shape


EQUILIBRIA_MULTISTART = 64
"""Quasi-random starts (those of stage 7) that :func:`find_equilibria` tries."""


def _distinct(robot, known: list[np.ndarray], yu: np.ndarray) -> bool:
    """Whether ``y_u(0) = yu`` starts a new equilibrium: its scaled unknowns differ from every
    one in ``known`` by more than 1e-6 1/m (the IVP from ``y_u(0)`` is unique)."""
    scale = unknown_scale(robot)
    return all(np.max(np.abs(scale * (yu - other))) > 1e-6 for other in known)


def find_equilibria(robot, q, wrench=None) -> list[Shape]:
    """Every distinct equilibrium of ``q`` under ``wrench`` that a deterministic multi-start
    finds, the stable ones first (each group in the order found); ``Shape.stability`` of each
    is computed. Raises :class:`ConvergenceError` when no start converges.

    Starts: the default cold solve (:func:`solve_shape`); Newton from ``y_u(0) = 0``; Newton
    from each start of the torsion sweep (``RESTART_TORSION`` of
    :mod:`ctrqp.mechanics.stages`, base moment sign flips) around the load-predicted start;
    the first :data:`EQUILIBRIA_MULTISTART` quasi-random starts of stage 7; under load,
    continuation from every distinct unloaded equilibrium of the first two kinds of starts,
    through folds (every landing of the first fold continued).
    """
    q = robot.check_q(q)
    w = check_wrench(wrench)
    search = Search()
    shapes: list[Shape] = []

    def keep(res, method):
        if converged(res) and _distinct(robot, [s.y_u0 for s in shapes], res[0]):
            shapes.append(build(robot, q, w, res, method))

    try:
        shapes.append(_solve(robot, q, w, None, search))
    except ConvergenceError:
        pass
    zero = np.zeros(robot.n + 2)
    keep(search.newton(robot, q, w, zero), "newton")
    for start in restart_starts(robot, q, w, zero):
        keep(search.newton(robot, q, w, start, STEP_ITER, 8), "restarts")
    for start in multistart_starts(robot, EQUILIBRIA_MULTISTART):
        keep(search.newton(robot, q, w, start, MAX_ITER, 8), "multistart")
    if np.any(w != 0.0):
        unloaded: list = []
        for start in (zero, *restart_starts(robot, q, np.zeros(6), zero)):
            res = search.newton(robot, q, np.zeros(6), start, STEP_ITER, 8, full=False)
            if converged(res) and _distinct(robot, [u[0] for u in unloaded], res[0]):
                unloaded.append(res)
        for base in unloaded:
            lam, end, prev, _ = ramp(robot, q, w, base, 0.0, search)
            if lam >= 1.0:
                keep(end, "continuation")
                continue
            for res in beyond_fold(robot, q, w, lam, end, prev, search, MAX_SNAPS, True):
                keep(res, "snap-through")
    if not shapes:
        raise _failure(q, w, search)
    return sorted(shapes, key=lambda shape: not shape.stable)
