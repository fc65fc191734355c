"""The fallback stages 5 and 7 of the shooting solve (see :mod:`ctrqp.mechanics.shooting`):
continuation through folds of the load path (snap-through) and the quasi-random multi-start.
They run only where stages 0-4 fail."""

from __future__ import annotations

import functools
from collections.abc import Iterator

import numpy as np

from ctrqp.mechanics.stages import (
    MAX_ITER,
    build,
    converged,
    equilibrium_guess,
    ramp,
    restarts,
    unknown_scale,
)

__all__ = ["MAX_SNAPS", "MULTISTART", "MULTISTART_BOX", "MULTISTART_CLOSE", "SNAP_LOAD",
           "SNAP_TORSION", "beyond_fold", "continued", "halton", "multistart", "multistart_starts",
           "snap", "snap_through"]

SNAP_LOAD = 0.02
"""Load fraction beyond a fold at which :func:`snap` restarts Newton."""

SNAP_TORSION = (2.0, 4.0, 6.0, 9.0, 13.0)
"""Amplitudes (1/m, in the scaled unknowns ``[u_z, m_xy / sum E I]``) of the displacement
along the critical mode tried by :func:`snap`, smallest first."""

MAX_SNAPS = 3
"""Folds that :func:`snap_through` jumps at most."""


def snap(robot, q, w, lam, res, prev, search) -> Iterator:
    """``(load fraction, Newton result)`` just beyond the fold that the continuation reached at
    ``lam`` with ``res`` (``prev`` the state before it): Newton at ``lam + SNAP_LOAD`` from
    ``res`` displaced along the critical mode (the right singular vector of the scaled
    ``B_u``) by the amplitudes :data:`SNAP_TORSION`, in the direction of the state's motion
    first; stable landings first."""
    scale = unknown_scale(robot)
    mode = np.linalg.svd(res[3] / scale[None, :])[2][-1] / scale
    motion = 1.0 if prev is None or mode @ (scale**2 * (res[0] - prev[0])) >= 0.0 else -1.0
    target = min(1.0, lam + SNAP_LOAD)
    unstable = []
    for amplitude in SNAP_TORSION:
        for sign in (motion, -motion):
            start = equilibrium_guess(robot, q, target * w, res[0] + sign * amplitude * mode,
                                       res[4][-1, 10:13])
            trial = search.newton(robot, q, target * w, start, full=target == 1.0)
            if not converged(trial):
                continue
            search.reached(target)
            if build(robot, q, target * w, trial, "snap-through").stable:
                yield target, trial
            else:
                unstable.append((target, trial))
    yield from unstable


def beyond_fold(robot, q, w, lam, res, prev, search, snaps: int, every: bool) -> Iterator:
    """Full-load results past the fold at ``lam``: each landing of :func:`snap` continued by
    :func:`continued` (``every``), or only the first."""
    for lam_j, landed in snap(robot, q, w, lam, res, prev, search):
        yield from continued(robot, q, w, lam_j, landed, search, snaps - 1)
        if not every:
            return


def continued(robot, q, w, lam, res, search, snaps: int) -> Iterator:
    """Full-load results of the continuation from ``res`` at ``lam``, through at most
    ``snaps`` folds (the first landing of each)."""
    lam, res, prev, _ = ramp(robot, q, w, res, lam, search)
    if lam >= 1.0:
        yield res
    elif snaps > 0:
        yield from beyond_fold(robot, q, w, lam, res, prev, search, snaps, False)


def snap_through(robot, q, w, yu, stall, search):
    """Stage 5: the first full-load result of the continuation through folds, from the stall
    of stage 2 (every landing of its fold tried) or, when the unloaded solve from ``yu``
    failed there, from the first unloaded equilibrium of the torsion sweep."""
    if stall is not None:
        results = beyond_fold(robot, q, w, *stall, search, MAX_SNAPS, True)
    else:
        base = restarts(robot, q, np.zeros(6), yu, search, full=False)
        results = iter(()) if base is None else continued(robot, q, w, 0.0, base, search,
                                                           MAX_SNAPS)
    return next(results, None)


MULTISTART = 256
"""Quasi-random starts of stage 7 (a Halton sequence, its first point, the centre, left out)."""

MULTISTART_BOX = (12.0, 3.0, 0.07)
"""Half-widths of the box of stage 7's starts around zero: ``u_1z(0)`` (1/m), ``u_iz(0)`` of
tubes 2..n (1/m) and ``m_xy^b(0)`` (N m), the range of the equilibria that stages 0-5 miss."""


@functools.lru_cache(maxsize=8)
def halton(count: int, dims: int) -> np.ndarray:
    """The first ``count`` points of the Halton sequence in ``[0, 1)^dims`` (unscrambled, the
    first point 0; read-only): in dimension ``j`` the radical inverse of the point's index in
    the ``j``-th prime base. The same numbers as ``scipy.stats.qmc.Halton(d=dims,
    scramble=False).random(count)``, without importing ``scipy.stats`` (about 0.6 s, paid by
    every process whose first solve reached stage 7 or 8)."""
    bases: list[int] = []
    candidate = 2
    while len(bases) < dims:
        if all(candidate % b for b in bases):
            bases.append(candidate)
        candidate += 1
    points = np.empty((count, dims))
    for j, base in enumerate(bases):
        for i in range(count):
            scale, value, k = 1.0, 0.0, i
            while k > 0:
                scale /= base
                value += scale * (k % base)
                k //= base
            points[i, j] = value
    points.setflags(write=False)
    return points


def multistart_starts(robot, count: int) -> np.ndarray:
    """The first ``count`` points after the centre of the Halton sequence (:func:`halton`),
    mapped into the box :data:`MULTISTART_BOX` (``count x (n + 2)``)."""
    u1, ui, m = MULTISTART_BOX
    box = np.r_[u1, np.full(robot.n - 1, ui), m, m]
    return (2.0 * halton(count + 1, robot.n + 2)[1:] - 1.0) * box


MULTISTART_CLOSE = 1e-2
"""Best residual (1/m) below which stage 7 makes its second pass."""


def multistart(robot, q, w, search):
    """Stage 7: Newton (line search of up to 8 halvings) from each start of
    :func:`multistart_starts` and, when none converged but some came within
    :data:`MULTISTART_CLOSE`, again with up to 20 halvings; the first stable equilibrium, else
    the first found, else ``None``."""
    first = None
    for halvings in (8, 20):
        if halvings == 20 and not search.best < MULTISTART_CLOSE:
            break
        for start in multistart_starts(robot, MULTISTART):
            res = search.newton(robot, q, w, start, MAX_ITER, halvings)
            if not converged(res):
                continue
            if build(robot, q, w, res, "multistart").stable:
                return res
            first = res if first is None else first
        if first is not None:
            break
    return first
