"""Robust shooting for the Cosserat-rod BVP (eqs. compact_odes .. boundary_definition).

Strategy, cheapest first; each stage stops as soon as the scaled boundary residual (1/m,
see :func:`ctrqp.mechanics.core.boundary`) is at most ``TOLERANCE``:

0. from a previous :class:`Shape`: chord iterations with its boundary Jacobian and
   value-only integrations (several times cheaper), while they converge fast;
1. damped Newton with the exact residual Jacobian ``B_u`` (first-order jets) and a
   backtracking line search, from ``guess`` (a previous :class:`Shape` or ``y_u0``: the
   warm start follows the equilibrium branch it is given) or, cold and unloaded, from
   ``y_u0 = 0`` (untwisted tubes, zero base moment -- deterministic);
2. load continuation (first for a cold loaded solve): solve unloaded from the same start,
   then apply the wrench in adaptive increments, each predicted from global equilibrium
   (``m(0) = L + p_tip x F``) and corrected by Newton;
3. Newton from a deterministic sweep of base torsions around the (load-)predicted start:
   near elastic instabilities Newton from zero can stall, and under load the branch
   followed from the unloaded shape can end at a fold (snap-through) before the full load
   while another equilibrium exists;
4. SciPy ``root(method="hybr")`` with the exact Jacobian;
5. under load, continuation through folds (snap-through): where the load continuation of
   stage 2 stalls at a fold of its branch (a singular ``B_u``), Newton restarts slightly
   beyond it from the fold state displaced along the critical mode (the singular vector of
   ``B_u``; first in the direction the state was moving, amplitudes
   :data:`SNAP_TORSION`), preferring a stable landing, and the continuation goes on from
   there, up to :data:`MAX_SNAPS` folds. This is the equilibrium that the robot reaches when
   the load is applied slowly;
6. after a warm start: the cold solve (stages 1-7 from ``y_u0 = 0``; method
   ``"cold-fallback"``: the warm start's branch is lost);
7. cold: Newton from the :data:`MULTISTART` quasi-random starts of a Halton sequence in the
   box :data:`MULTISTART_BOX` (a short line search, then a full one where the first pass came
   close), the first stable equilibrium found, else the first found.

Stages 5-7 run only where stages 0-4 fail, so every equilibrium those find is unchanged.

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
from collections.abc import Iterator, Sequence

import numpy as np
import scipy.optimize

from ctrqp.errors import ConfigurationError, ConvergenceError, UnstableEquilibriumWarning
from ctrqp.mechanics import core
from ctrqp.mechanics.shape import Shape

TOLERANCE = 1e-10
"""Convergence threshold on the max-norm of the scaled boundary residual (1/m)."""

MAX_ITER = 30
"""Newton iterations of a direct solve (line search: up to 20 halvings)."""

STEP_ITER = 10
"""Newton iterations of one continuation increment (line search: up to 6 halvings): an
increment that needs more is halved instead."""


def check_wrench(wrench: Sequence[float] | np.ndarray | None) -> np.ndarray:
    """The tip wrench ``[F, L]`` as a float array (zeros for ``None``)."""
    if wrench is None:
        return np.zeros(6)
    arr = np.asarray(wrench, dtype=np.float64)
    if arr.shape != (6,):
        raise ConfigurationError(f"wrench must be [Fx, Fy, Fz, Lx, Ly, Lz], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigurationError(f"wrench must be finite, got {arr}")
    return arr


def initial_guess(robot, guess) -> np.ndarray:
    """``y_u(0)`` to start from: a previous shape's, an explicit vector, or zeros."""
    nu = robot.n + 2
    if guess is None:
        return np.zeros(nu)
    if isinstance(guess, Shape):
        if guess.robot.n != robot.n:
            raise ConfigurationError("guess shape belongs to a robot with another tube count")
        return guess.y_u0.copy()
    arr = np.asarray(guess, dtype=np.float64)
    if arr.shape != (nu,) or not np.all(np.isfinite(arr)):
        raise ConfigurationError(f"guess y_u0 must be {nu} finite numbers, got {arr}")
    return arr


def _newton(robot, q, w, yu, max_iter=MAX_ITER, max_halvings=20):
    try:
        return core.newton(robot.tube_table, q, w, yu, robot.max_step, TOLERANCE, max_iter,
                           max_halvings)
    except np.linalg.LinAlgError:  # singular B_u inside numba's LAPACK call
        return None


def _converged(res) -> bool:
    return res is not None and bool(res[6])


class _Search:
    """Bookkeeping of one solve for :class:`ConvergenceError`: the starts tried (fresh
    initial guesses at any load; continuation increments excluded), the best finite residual
    under the full load and the largest load fraction at which an equilibrium was found."""

    def __init__(self) -> None:
        self.starts = 0
        self.best = math.inf
        self.load = math.nan

    def record(self, res):
        """Note a full-load result (``None`` allowed); returns it."""
        if res is not None and res[1] < self.best:  # never inf or NaN
            self.best = float(res[1])
        return res

    def reached(self, lam: float) -> None:
        """Note an equilibrium found at load fraction ``lam``."""
        if not self.load >= lam:
            self.load = lam

    def newton(self, robot, q, w, yu, max_iter=MAX_ITER, max_halvings=20, *, full=True):
        """Newton from a fresh start, under the full load unless ``full`` is false."""
        self.starts += 1
        res = _newton(robot, q, w, yu, max_iter, max_halvings)
        return self.record(res) if full else res


def _equilibrium_guess(robot, q, w, yu, tip):
    """Predict ``y_u(0)`` under load ``w`` from global equilibrium of the robot with tip ``tip``.

    The internal moment at the base is ``m(0) = L + p_tip x F`` (world frame); its body-frame
    bending part is ``m_xy^b(0)`` and its axial part ``G sum J_i u_iz(0)``.
    """
    n = robot.n
    a = q[0] - q[1] * yu[0]
    c, s_ = np.cos(a), np.sin(a)
    R0 = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    m = R0.T @ (w[3:] + np.cross(tip, w[:3]))
    gj = robot.tube_table[:, 1]
    out = yu.copy()
    out[:n] += (m[2] - gj @ yu[:n]) / gj.sum()
    out[n:] = m[:2]
    return out


CHORD_ITER = 6
"""Chord iterations tried on a warm start before Newton."""


def _chord(robot, q, w, yu, B):
    """Chord iterations from a neighbouring shape's ``B_u``, packed like a Newton result (the
    matrix kept is ``B``); ``None`` when they do not converge fast."""
    try:
        out = core.chord(robot.tube_table, q, w, yu, B, robot.max_step, TOLERANCE, CHORD_ITER)
    except np.linalg.LinAlgError:  # singular B
        return None
    yu, residual, iterations, path, evals, ok = out
    return (yu, residual, iterations, B, path, evals, ok) if ok else None


def _ramp(robot, q, w, res, lam, search):
    """Continue the Newton result ``res`` at load ``lam w`` toward ``w`` in adaptive
    increments, each predicted from global equilibrium and corrected by Newton. Returns
    ``(lam reached, its result, the result before it or None, RHS evaluations)``; ``lam < 1``
    when an increment of 1/1024 no longer converges (a fold of the branch)."""
    dlam, prev, evals = 1.0, None, 0
    while lam < 1.0:
        target = min(1.0, lam + dlam)
        trial = _newton(robot, q, target * w,
                        _equilibrium_guess(robot, q, target * w, res[0], res[4][-1, 10:13]),
                        STEP_ITER, 6)
        if target == 1.0:
            search.record(trial)
        if _converged(trial):
            evals += trial[5]
            prev, lam, res = res, target, trial
            search.reached(lam)
            dlam = min(2.0 * dlam, 1.0)
        else:
            dlam *= 0.5
            if dlam < 1.0 / 1024:
                break
    return lam, res, prev, evals


def _continuation(robot, q, w, yu, search):
    """Solve unloaded from ``yu``, then ramp the wrench to ``w``: ``(Newton result at full
    load, None)``, or ``(None, (lam, result, previous result))`` where the ramp stalled
    (``(None, None)`` when the unloaded solve failed)."""
    res = search.newton(robot, q, np.zeros(6), yu, full=False)
    if not _converged(res):
        return None, None
    search.reached(0.0)
    lam, end, prev, evals = _ramp(robot, q, w, res, 0.0, search)
    if lam < 1.0:
        return None, (lam, end, prev)
    return (*end[:5], res[5] + evals, True), None


RESTART_TORSION = (-2.0, 2.0, -4.0, 4.0, -6.0, 6.0, -8.0, 8.0, -10.0, 10.0)
"""Offsets (1/m) of ``u_1z(0)`` tried by :func:`_restarts`, smallest first."""


def _restart_starts(robot, q, w, yu) -> Iterator[np.ndarray]:
    """The deterministic sweep of starts around the equilibrium-predicted ``y_u(0)``.

    Near an elastic instability Newton from ``y_u0`` can stall in a local minimum of the
    residual; under load the branch followed from the unloaded solution can end at a fold
    before the full load while another equilibrium exists, typically one where the long
    transmission of tube 1 stores a large twist. The sweep offsets ``u_1z(0)``
    (``RESTART_TORSION``) and flips the signs of the predicted base bending moment.
    """
    base = _newton(robot, q, np.zeros(6), yu) if np.any(w != 0.0) else None
    start = yu if not _converged(base) else _equilibrium_guess(
        robot, q, w, base[0], base[4][-1, 10:13])
    n = robot.n
    flips = ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)) if np.any(start[n:]) else (
        (1.0, 1.0),)
    for du in RESTART_TORSION:
        for sx, sy in flips:
            trial = start.copy()
            trial[0] += du
            trial[n] *= sx
            trial[n + 1] *= sy
            yield trial


def _restarts(robot, q, w, yu, search, full=True):
    """Newton from :func:`_restart_starts` until one converges (``None`` if none does);
    ``full``: ``w`` is the full load of the search."""
    for trial in _restart_starts(robot, q, w, yu):
        res = search.newton(robot, q, w, trial, STEP_ITER, 8, full=full)
        if _converged(res):
            return res
    return None


def _scipy_root(robot, q, w, yu, search):
    tp, max_step = robot.tube_table, robot.max_step
    nu = robot.n + 2
    S1 = core.unknown_seeds(robot.n)

    def fun(y):
        r, Bu, norm, _, _, _ = core.boundary_residual(tp, q, w, y, S1, np.zeros(0), max_step)
        if not np.isfinite(norm):
            return np.full(nu, 1e6), np.eye(nu)
        return r, Bu

    search.starts += 1
    sol = scipy.optimize.root(fun, yu, jac=True, method="hybr", options={"xtol": 1e-14})
    # polish with Newton so that the result meets the tolerance and carries the path
    res = search.record(_newton(robot, q, w, sol.x))
    return res if _converged(res) else None


SNAP_LOAD = 0.02
"""Load fraction beyond a fold at which :func:`_snap` restarts Newton."""

SNAP_TORSION = (2.0, 4.0, 6.0, 9.0, 13.0)
"""Amplitudes (1/m, in the scaled unknowns ``[u_z, m_xy / sum E I]``) of the displacement
along the critical mode tried by :func:`_snap`, smallest first."""

MAX_SNAPS = 3
"""Folds that :func:`_snap_through` jumps at most."""


def _build(robot, q, w, res, method: str) -> Shape:
    yu, residual, iterations, Bu, path, evals, _ = res
    return Shape.from_path(robot, q, w, path, y_u0=yu, residual=float(residual),
                           iterations=int(iterations), rhs_evaluations=int(evals),
                           chord_matrix=Bu, method=method)


def _unknown_scale(robot) -> np.ndarray:
    """Scale of the unknowns ``[u_1z..u_nz (1/m), m_x, m_y (N m)]`` that makes them 1/m."""
    return np.r_[np.ones(robot.n), np.full(2, 1.0 / robot.tube_table[:, 0].sum())]


def _snap(robot, q, w, lam, res, prev, search) -> Iterator:
    """``(load fraction, Newton result)`` just beyond the fold that the continuation reached at
    ``lam`` with ``res`` (``prev`` the state before it): Newton at ``lam + SNAP_LOAD`` from
    ``res`` displaced along the critical mode (the right singular vector of the scaled
    ``B_u``) by the amplitudes :data:`SNAP_TORSION`, in the direction of the state's motion
    first; stable landings first."""
    scale = _unknown_scale(robot)
    mode = np.linalg.svd(res[3] / scale[None, :])[2][-1] / scale
    motion = 1.0 if prev is None or mode @ (scale**2 * (res[0] - prev[0])) >= 0.0 else -1.0
    target = min(1.0, lam + SNAP_LOAD)
    unstable = []
    for amplitude in SNAP_TORSION:
        for sign in (motion, -motion):
            start = _equilibrium_guess(robot, q, target * w, res[0] + sign * amplitude * mode,
                                       res[4][-1, 10:13])
            trial = search.newton(robot, q, target * w, start, full=target == 1.0)
            if not _converged(trial):
                continue
            search.reached(target)
            if _build(robot, q, target * w, trial, "snap-through").stable:
                yield target, trial
            else:
                unstable.append((target, trial))
    yield from unstable


def _beyond_fold(robot, q, w, lam, res, prev, search, snaps: int, every: bool) -> Iterator:
    """Full-load results past the fold at ``lam``: each landing of :func:`_snap` continued by
    :func:`_continued` (``every``), or only the first."""
    for lam_j, landed in _snap(robot, q, w, lam, res, prev, search):
        yield from _continued(robot, q, w, lam_j, landed, search, snaps - 1)
        if not every:
            return


def _continued(robot, q, w, lam, res, search, snaps: int) -> Iterator:
    """Full-load results of the continuation from ``res`` at ``lam``, through at most
    ``snaps`` folds (the first landing of each)."""
    lam, res, prev, _ = _ramp(robot, q, w, res, lam, search)
    if lam >= 1.0:
        yield res
    elif snaps > 0:
        yield from _beyond_fold(robot, q, w, lam, res, prev, search, snaps, False)


def _snap_through(robot, q, w, yu, stall, search):
    """Stage 5: the first full-load result of the continuation through folds, from the stall
    of stage 2 (every landing of its fold tried) or, when the unloaded solve from ``yu``
    failed there, from the first unloaded equilibrium of the torsion sweep."""
    if stall is not None:
        results = _beyond_fold(robot, q, w, *stall, search, MAX_SNAPS, True)
    else:
        base = _restarts(robot, q, np.zeros(6), yu, search, full=False)
        results = iter(()) if base is None else _continued(robot, q, w, 0.0, base, search,
                                                           MAX_SNAPS)
    return next(results, None)


MULTISTART = 256
"""Quasi-random starts of stage 7 (a Halton sequence, its first point, the centre, left out)."""

MULTISTART_BOX = (12.0, 3.0, 0.07)
"""Half-widths of the box of stage 7's starts around zero: ``u_1z(0)`` (1/m), ``u_iz(0)`` of
tubes 2..n (1/m) and ``m_xy^b(0)`` (N m), the range of the equilibria that stages 0-5 miss."""


def _multistart_starts(robot, count: int) -> np.ndarray:
    """The first ``count`` points after the centre of the Halton sequence, mapped into the box
    :data:`MULTISTART_BOX` (``count x (n + 2)``)."""
    from scipy.stats import qmc

    u1, ui, m = MULTISTART_BOX
    box = np.r_[u1, np.full(robot.n - 1, ui), m, m]
    points = qmc.Halton(d=robot.n + 2, scramble=False).random(count + 1)[1:]
    return (2.0 * points - 1.0) * box


MULTISTART_CLOSE = 1e-2
"""Best residual (1/m) below which stage 7 makes its second pass."""


def _multistart(robot, q, w, search):
    """Stage 7: Newton (line search of up to 8 halvings) from each start of
    :func:`_multistart_starts` and, when none converged but some came within
    :data:`MULTISTART_CLOSE`, again with up to 20 halvings; the first stable equilibrium, else
    the first found, else ``None``."""
    first = None
    for halvings in (8, 20):
        if halvings == 20 and not search.best < MULTISTART_CLOSE:
            break
        for start in _multistart_starts(robot, MULTISTART):
            res = search.newton(robot, q, w, start, MAX_ITER, halvings)
            if not _converged(res):
                continue
            if _build(robot, q, w, res, "multistart").stable:
                return res
            first = res if first is None else first
        if first is not None:
            break
    return first


def _solve(robot, q, w, guess, search, *, fallbacks: bool = True) -> Shape:
    """Stages 0-7 (see the module notes; without ``fallbacks`` only 0-4: the solver as it was
    before stages 5-7) for validated inputs."""
    yu = initial_guess(robot, guess)
    loaded = bool(np.any(w != 0.0))
    res = stall = None
    method = "chord"
    if isinstance(guess, Shape):
        search.starts += 1
        res = search.record(_chord(robot, q, w, yu, guess.chord_matrix))
    if not _converged(res):
        method = "newton"
    if not _converged(res) and (guess is not None or not loaded):
        res = search.newton(robot, q, w, yu)
    if not _converged(res) and loaded:
        method = "continuation"
        res, stall = _continuation(robot, q, w, yu, search)
    if not _converged(res):
        method = "restarts"
        res = _restarts(robot, q, w, yu, search)
    if not _converged(res):
        method = "scipy-root"
        res = _scipy_root(robot, q, w, yu, search)
    if not _converged(res) and loaded and fallbacks:
        method = "snap-through"
        res = _snap_through(robot, q, w, yu, stall, search)
    if not _converged(res) and guess is not None and fallbacks:  # stage 6: the cold solve
        return dataclasses.replace(_solve(robot, q, w, None, search), method="cold-fallback")
    if not _converged(res) and fallbacks:
        method = "multistart"
        res = _multistart(robot, q, w, search)
    if not _converged(res):
        raise _failure(q, w, search)
    return _build(robot, q, w, res, method)


def _failure(q, w, search) -> ConvergenceError:
    load = ("" if math.isnan(search.load) or search.load >= 1.0 else
            f"; the load continuation reached {search.load:.3g} of the wrench")
    return ConvergenceError(
        f"no equilibrium found for q = {np.array2string(q, precision=6)}, wrench = "
        f"{np.array2string(w, precision=6)}: best finite scaled boundary residual "
        f"{search.best:.3g} 1/m (tolerance {TOLERANCE:g}) after {search.starts} starts of "
        f"Newton, load continuation, restarts, SciPy root, snap-through and quasi-random "
        f"multi-start{load}",
        residual=search.best, starts=search.starts, load=search.load, q=q, wrench=w)


def solve_shape(robot, q, wrench=None, *, guess=None, check_stability: bool = True,
                fallbacks: bool = True) -> Shape:
    """Solve the BVP for joints ``q`` and tip wrench ``[F, L]``; see the module docstring.

    With ``check_stability`` (default) an elastically unstable solution raises an
    :class:`~ctrqp.errors.UnstableEquilibriumWarning` (the test costs about one Newton
    iteration and is cached on the shape). ``fallbacks=False`` stops after stage 4 (the
    solver without the snap-through, cold and multi-start fallbacks, for comparisons).
    """
    q = robot.check_q(q)
    w = check_wrench(wrench)
    if (isinstance(guess, Shape) and guess.robot == robot and np.array_equal(guess.q, q)
            and np.array_equal(guess.wrench, w)):
        return guess  # the same problem: its solution
    shape = _solve(robot, q, w, guess, _Search(), fallbacks=fallbacks)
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
    scale = _unknown_scale(robot)
    return all(np.max(np.abs(scale * (yu - other))) > 1e-6 for other in known)


def find_equilibria(robot, q, wrench=None) -> list[Shape]:
    """Every distinct equilibrium of ``q`` under ``wrench`` that a deterministic multi-start
    finds, the stable ones first (each group in the order found); ``Shape.stability`` of each
    is computed. Raises :class:`ConvergenceError` when no start converges.

    Starts: the default cold solve (:func:`solve_shape`); Newton from ``y_u(0) = 0``; Newton
    from each start of the torsion sweep (:data:`RESTART_TORSION`, base moment sign flips)
    around the load-predicted start; the first :data:`EQUILIBRIA_MULTISTART` quasi-random
    starts of stage 7; under load, continuation from every distinct unloaded equilibrium of
    the first two kinds of starts, through folds (every landing of the first fold continued).
    """
    q = robot.check_q(q)
    w = check_wrench(wrench)
    search = _Search()
    shapes: list[Shape] = []

    def keep(res, method):
        if _converged(res) and _distinct(robot, [s.y_u0 for s in shapes], res[0]):
            shapes.append(_build(robot, q, w, res, method))

    try:
        shapes.append(_solve(robot, q, w, None, search))
    except ConvergenceError:
        pass
    zero = np.zeros(robot.n + 2)
    keep(search.newton(robot, q, w, zero), "newton")
    for start in _restart_starts(robot, q, w, zero):
        keep(search.newton(robot, q, w, start, STEP_ITER, 8), "restarts")
    for start in _multistart_starts(robot, EQUILIBRIA_MULTISTART):
        keep(search.newton(robot, q, w, start, MAX_ITER, 8), "multistart")
    if np.any(w != 0.0):
        unloaded: list = []
        for start in (zero, *_restart_starts(robot, q, np.zeros(6), zero)):
            res = search.newton(robot, q, np.zeros(6), start, STEP_ITER, 8, full=False)
            if _converged(res) and _distinct(robot, [u[0] for u in unloaded], res[0]):
                unloaded.append(res)
        for base in unloaded:
            lam, end, prev, _ = _ramp(robot, q, w, base, 0.0, search)
            if lam >= 1.0:
                keep(end, "continuation")
                continue
            for res in _beyond_fold(robot, q, w, lam, end, prev, search, MAX_SNAPS, True):
                keep(res, "snap-through")
    if not shapes:
        raise _failure(q, w, search)
    return sorted(shapes, key=lambda shape: not shape.stable)
