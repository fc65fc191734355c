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
4. SciPy ``root(method="hybr")`` with the exact Jacobian.

If none converges, :class:`~ctrqp.errors.ConvergenceError` carries the best residual. A NaN
residual is never taken as converged.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.optimize

from ctrqp.errors import ConfigurationError, ConvergenceError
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


def _continuation(robot, q, w, yu):
    """Ramp the wrench from 0 to ``w`` with equilibrium predictors; the Newton result at full
    load or ``None``."""
    res = _newton(robot, q, np.zeros(6), yu)
    if res is None or not res[6]:
        return None
    lam, dlam = 0.0, 1.0
    evals = res[5]
    while lam < 1.0:
        target = min(1.0, lam + dlam)
        trial = _newton(robot, q, target * w,
                        _equilibrium_guess(robot, q, target * w, res[0], res[4][-1, 10:13]),
                        STEP_ITER, 6)
        if trial is not None and trial[6]:
            evals += trial[5]
            lam, res = target, trial
            dlam = min(2.0 * dlam, 1.0)
        else:
            dlam *= 0.5
            if dlam < 1.0 / 1024:
                return None
    return (*res[:5], evals, True)


RESTART_TORSION = (-2.0, 2.0, -4.0, 4.0, -6.0, 6.0, -8.0, 8.0, -10.0, 10.0)
"""Offsets (1/m) of ``u_1z(0)`` tried by :func:`_restarts`, smallest first."""


def _restarts(robot, q, w, yu):
    """Newton from a deterministic sweep around the equilibrium-predicted ``y_u(0)``.

    Near an elastic instability Newton from ``y_u0`` can stall in a local minimum of the
    residual; under load the branch followed from the unloaded solution can end at a fold
    before the full load while another equilibrium exists, typically one where the long
    transmission of tube 1 stores a large twist. The sweep offsets ``u_1z(0)``
    (``RESTART_TORSION``) and flips the signs of the predicted base bending moment.
    """
    base = _newton(robot, q, np.zeros(6), yu) if np.any(w != 0.0) else None
    start = yu if base is None or not base[6] else _equilibrium_guess(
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
            res = _newton(robot, q, w, trial, STEP_ITER, 8)
            if res is not None and res[6]:
                return res
    return None


def _scipy_root(robot, q, w, yu):
    tp, max_step = robot.tube_table, robot.max_step
    nu = robot.n + 2
    S1 = core.unknown_seeds(robot.n)

    def fun(y):
        r, Bu, norm, _, _, _ = core.boundary_residual(tp, q, w, y, S1, np.zeros(0), max_step)
        if not np.isfinite(norm):
            return np.full(nu, 1e6), np.eye(nu)
        return r, Bu

    sol = scipy.optimize.root(fun, yu, jac=True, method="hybr", options={"xtol": 1e-14})
    # polish with Newton so that the result meets the tolerance and carries the path
    res = _newton(robot, q, w, sol.x)
    if res is not None and res[6]:
        return res
    return None


def solve_shape(robot, q, wrench=None, *, guess=None) -> Shape:
    """Solve the BVP for joints ``q`` and tip wrench ``[F, L]``; see the module docstring."""
    q = robot.check_q(q)
    w = check_wrench(wrench)
    if (isinstance(guess, Shape) and guess.robot == robot and np.array_equal(guess.q, q)
            and np.array_equal(guess.wrench, w)):
        return guess  # the same problem: its solution
    yu = initial_guess(robot, guess)
    loaded = bool(np.any(w != 0.0))
    best = np.inf
    res = None
    method = "chord"
    if isinstance(guess, Shape):
        res = _chord(robot, q, w, yu, guess.chord_matrix)
    if res is None or not res[6]:
        method = "newton"
    if (res is None or not res[6]) and (guess is not None or not loaded):
        res = _newton(robot, q, w, yu)
        if res is not None:
            best = res[1]
    if (res is None or not res[6]) and loaded:
        method = "continuation"
        res = _continuation(robot, q, w, yu)
    if res is None or not res[6]:
        method = "restarts"
        res = _restarts(robot, q, w, yu)
    if res is None or not res[6]:
        method = "scipy-root"
        res = _scipy_root(robot, q, w, yu)
    if res is None or not res[6]:
        raise ConvergenceError(
            f"shooting did not converge for q = {np.array2string(q, precision=6)}, wrench = "
            f"{np.array2string(w, precision=6)}: best scaled boundary residual {best:.3g} 1/m "
            f"(tolerance {TOLERANCE:g}) after Newton, load continuation, restarts and SciPy root",
            residual=best, q=q, wrench=w)
    yu, residual, iterations, Bu, path, evals, _ = res
    return Shape.from_path(robot, q, w, path, y_u0=yu, residual=float(residual),
                           iterations=int(iterations), rhs_evaluations=int(evals),
                           chord_matrix=Bu, method=method)
