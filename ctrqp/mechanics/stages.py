"""The stages 0-4 of the shooting solve (see :mod:`ctrqp.mechanics.shooting`): Newton with
the exact boundary Jacobian, chord iterations from a neighbouring shape, load continuation
with equilibrium and secant predictors, the deterministic torsion sweep and SciPy's
``root``; and the bookkeeping of one solve (:class:`Search`). Results are packed as the
numba core returns them: ``(y_u0, residual, iterations, B_u, path, rhs evaluations,
converged, nodes)``, ``nodes`` the Jacobi fields at the grid nodes of the last integration
where it had first-order jets (Newton; ``None`` after chord iterations)."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
from numpy.typing import ArrayLike

from ctrqp.errors import ConfigurationError
from ctrqp.mechanics import core, torsion
from ctrqp.mechanics.shape import Shape

__all__ = ["CHORD_ITER", "JUMP_ITERATIONS", "MAX_ITER", "RESTART_TORSION", "STABLE_INCREMENT",
           "STEP_ITER", "TOLERANCE", "WARM_HALVINGS", "Search", "build", "check_wrench", "chord",
           "cold_start", "continuation", "converged", "equilibrium_guess", "initial_guess",
           "newton", "ramp", "reduced_start", "restart_starts", "restarts", "scipy_root",
           "unknown_scale"]

TOLERANCE = 1e-10
"""Convergence threshold on the max-norm of the scaled boundary residual (1/m)."""

MAX_ITER = 30
"""Newton iterations of a direct solve (line search: up to 20 halvings)."""

STEP_ITER = 10
"""Newton iterations of one continuation increment (line search: up to 6 halvings): an
increment that needs more is halved instead."""


def check_wrench(wrench: ArrayLike | None) -> np.ndarray:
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


def cold_start(robot, q) -> np.ndarray:
    """``y_u(0)`` from which a cold unloaded Newton starts: the solution of the problem
    reduced to torsion (:func:`ctrqp.mechanics.torsion.start`; zero where nothing twists or the
    reduced Newton fails)."""
    return torsion.start(robot.tube_table, q, robot.max_step, TOLERANCE, MAX_ITER, 20)


WARM_HALVINGS = 8
"""Line-search halvings of the reduced Newton of :func:`reduced_start` (up to
:data:`STEP_ITER` iterations)."""


def reduced_start(robot, q, yu) -> np.ndarray:
    """``y_u(0)`` from which a warm unloaded solve starts its chord iterations: the solution
    of the problem reduced to torsion (the full problem's to round-off) by Newton from the
    torsions of ``yu``, the neighbour's (:func:`ctrqp.mechanics.torsion.warm_start`; zero
    where nothing twists, ``yu`` where that Newton does not converge). On the unloaded half
    of the honest benchmark set the chord iterations then accept at once (one value-only
    integration), and the warm solve takes about half the time of chord iterations from
    ``yu`` (four in the median)."""
    return torsion.warm_start(robot.tube_table, q, yu, robot.max_step, TOLERANCE,
                              STEP_ITER, WARM_HALVINGS)


def newton(robot, q, w, yu, max_iter=MAX_ITER, max_halvings=20):
    """Damped Newton from ``yu`` (``None`` where numba's LAPACK meets a singular ``B_u``)."""
    try:
        return core.newton(robot.tube_table, q, w, yu, robot.max_step, TOLERANCE, max_iter,
                           max_halvings)
    except np.linalg.LinAlgError:  # singular B_u inside numba's LAPACK call
        return None


def converged(res) -> bool:
    """Whether a packed result exists and met the tolerance."""
    return res is not None and bool(res[6])


class Search:
    """Bookkeeping of one solve for :class:`ConvergenceError`: the starts tried (fresh
    initial guesses at any load; continuation increments excluded), the best finite residual
    under the full load and the largest load fraction at which an equilibrium was found; and
    the Jacobi tests made on the way (:meth:`stable`), for the shape built at the end."""

    def __init__(self) -> None:
        self.starts = 0
        self.best = math.inf
        self.load = math.nan
        self.tests: list[tuple] = []

    def stable(self, robot, q, w, res) -> bool:
        """Whether the converged result ``res`` at load ``w`` is a stable equilibrium (its
        Jacobi test is kept: :meth:`test_of`)."""
        test = build(robot, q, w, res, "continuation").jacobi_test
        self.tests.append((res, test))
        return test.stable

    def test_of(self, res):
        """The Jacobi test :meth:`stable` made on ``res`` (the same ``y_u(0)`` array: a result
        repacked with its evaluations counted, as :func:`continuation` returns it), else
        ``None``."""
        return next((test for r, test in self.tests if r[0] is res[0]), None)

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
        res = newton(robot, q, w, yu, max_iter, max_halvings)
        return self.record(res) if full else res


def equilibrium_guess(robot, q, w, yu, tip):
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


CHORD_ITER = 10
"""Chord (Broyden) iterations tried on a warm start before Newton: with 10, 82 % of the
warm starts of the honest benchmark set finish without Newton (68 % with 6)."""


def chord(robot, q, w, yu, B):
    """Chord iterations from a neighbouring shape's ``B_u``, packed like a Newton result (the
    matrix kept is ``B``); where they do not converge fast, the result is not converged and
    carries their best iterate, from which Newton goes on; ``None`` for a singular ``B``."""
    try:
        out = core.chord(robot.tube_table, q, w, yu, B, robot.max_step, TOLERANCE, CHORD_ITER)
    except np.linalg.LinAlgError:  # singular B
        return None
    yu, residual, iterations, path, evals, ok = out
    return yu, residual, iterations, B, path, evals, ok, None


STABLE_INCREMENT = 1.0 / 64
"""Smallest load increment of :func:`ramp` that may be refused for landing on an unstable
equilibrium while the branch followed is stable: below it the branch itself has lost
stability there, and the continuation goes on along it."""

JUMP_ITERATIONS = 4
"""Newton iterations from which :func:`ramp` tests the equilibrium an increment landed on: a
correction in fewer started inside Newton's quadratic convergence region of that equilibrium,
the one nearest the prediction, so on the branch followed (on the honest benchmark set and on
random configurations under 0.25 N, testing every increment refused no more jumps)."""


def _increment(dlam: float, iterations: int) -> float:
    """The next load increment after one that Newton corrected in ``iterations``: doubled
    after a quick correction (<= 4), kept after a slower one (<= 7), else halved."""
    if iterations <= 4:
        return min(2.0 * dlam, 1.0)
    return dlam if iterations <= 7 else 0.5 * dlam


def ramp(robot, q, w, res, lam, search):
    """Continue the Newton result ``res`` at load ``lam w`` toward ``w`` in adaptive
    increments (:func:`_increment`), each corrected by Newton from a predictor: the secant
    through the last two equilibria, the first one from global equilibrium
    (:func:`equilibrium_guess`). While the branch is stable, an increment of at least
    :data:`STABLE_INCREMENT` that lands on an unstable equilibrium (tested where Newton took
    :data:`JUMP_ITERATIONS` or more) is refused and halved: a long increment can jump to
    another branch, whose equilibrium the robot does not reach when the load grows slowly.
    Returns ``(lam reached, its result, the result before it or None,
    RHS evaluations)``; ``lam < 1`` when an increment of 1/1024 no longer converges (a fold of
    the branch)."""
    dlam, prev, evals, before = 1.0, None, 0, None  # before: (lam, y_u0) of prev
    stable = None  # whether the branch is stable at lam: asked when an increment lands unstable
    while lam < 1.0:
        target = min(1.0, lam + dlam)
        start = (equilibrium_guess(robot, q, target * w, res[0], res[4][-1, 10:13])
                 if before is None else
                 res[0] + (res[0] - before[1]) * ((target - lam) / (lam - before[0])))
        trial = newton(robot, q, target * w, start, STEP_ITER, 6)
        if target == 1.0:
            search.record(trial)
        if converged(trial) and stable is not False and trial[2] >= JUMP_ITERATIONS:
            if search.stable(robot, q, target * w, trial):
                stable = True
            elif stable is None and not search.stable(robot, q, lam * w, res):
                stable = False  # the branch was unstable already: no test from here on
            elif dlam >= STABLE_INCREMENT:
                trial, stable = None, True  # jumped off a stable branch: a shorter increment
            else:
                stable = False  # the branch itself loses stability here
        if converged(trial):
            evals += trial[5]
            before = (lam, res[0])
            prev, lam, res = res, target, trial
            search.reached(lam)
            dlam = _increment(dlam, int(trial[2]))
        else:
            dlam *= 0.5
            if dlam < 1.0 / 1024:
                break
    return lam, res, prev, evals


def continuation(robot, q, w, yu, search):
    """Solve unloaded from ``yu``, then ramp the wrench to ``w``: ``(Newton result at full
    load, None)``, or ``(None, (lam, result, previous result))`` where the ramp stalled
    (``(None, None)`` when the unloaded solve failed)."""
    res = search.newton(robot, q, np.zeros(6), yu, full=False)
    if not converged(res):
        return None, None
    search.reached(0.0)
    lam, end, prev, evals = ramp(robot, q, w, res, 0.0, search)
    if lam < 1.0:
        return None, (lam, end, prev)
    return (*end[:5], res[5] + evals, True, end[7]), None


RESTART_TORSION = torsion.SWEEP
"""Offsets (1/m) of ``u_1z(0)`` tried by :func:`restarts`, smallest first (those of the
reduced problem's sweep, :data:`ctrqp.mechanics.torsion.SWEEP`)."""


def restart_starts(robot, q, w, yu) -> Iterator[np.ndarray]:
    """The deterministic sweep of starts around the equilibrium-predicted ``y_u(0)``.

    Near an elastic instability Newton from ``y_u0`` can stall in a local minimum of the
    residual; under load the branch followed from the unloaded solution can end at a fold
    before the full load while another equilibrium exists, typically one where the long
    transmission of tube 1 stores a large twist. The sweep offsets ``u_1z(0)``
    (``RESTART_TORSION``) and flips the signs of the predicted base bending moment.
    """
    base = newton(robot, q, np.zeros(6), yu) if np.any(w != 0.0) else None
    start = yu if base is None or not converged(base) else equilibrium_guess(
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


def restarts(robot, q, w, yu, search, full=True):
    """Newton from :func:`restart_starts` until one converges (``None`` if none does);
    ``full``: ``w`` is the full load of the search."""
    for trial in restart_starts(robot, q, w, yu):
        res = search.newton(robot, q, w, trial, torsion.SWEEP_ITER, torsion.SWEEP_HALVINGS,
                            full=full)
        if converged(res):
            return res
    return None


def scipy_root(robot, q, w, yu, search):
    """Stage 4: SciPy ``root(method="hybr")`` with the exact Jacobian, polished by Newton
    (SciPy's optimiser imported here: few solves get this far, and a batch worker starts
    faster without it)."""
    import scipy.optimize

    tp, max_step = robot.tube_table, robot.max_step
    nu = robot.n + 2
    S1 = core.unknown_seeds(robot.n)

    def fun(y):
        r, Bu, norm, _, _, _, _ = core.boundary_residual(tp, q, w, y, S1, np.zeros(0), max_step,
                                                         False)
        if not np.isfinite(norm):
            return np.full(nu, 1e6), np.eye(nu)
        return r, Bu

    search.starts += 1
    sol = scipy.optimize.root(fun, yu, jac=True, method="hybr", options={"xtol": 1e-14})
    # polish with Newton so that the result meets the tolerance and carries the path
    res = search.record(newton(robot, q, w, sol.x))
    return res if converged(res) else None


def build(robot, q, w, res, method: str, test=None) -> Shape:
    """The :class:`Shape` of a converged packed result (its Jacobi fields kept for the test,
    :meth:`Shape.with_fields`, or the ``test`` already made on it)."""
    yu, residual, iterations, Bu, path, evals, _, nodes = res
    shape = Shape.from_path(robot, q, w, path, y_u0=yu, residual=float(residual),
                            iterations=int(iterations), rhs_evaluations=int(evals),
                            chord_matrix=Bu, method=method)
    if test is not None:
        return shape.with_test(test)
    return shape if nodes is None else shape.with_fields(np.ascontiguousarray(path[:, 0]), nodes,
                                                         1, Bu)


def unknown_scale(robot) -> np.ndarray:
    """Scale of the unknowns ``[u_1z..u_nz (1/m), m_x, m_y (N m)]`` that makes them 1/m."""
    return np.r_[np.ones(robot.n), np.full(2, 1.0 / robot.tube_table[:, 0].sum())]
