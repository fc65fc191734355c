"""The one seam of a batch evaluation: :func:`evaluate_chunk` turns a chunk of configurations
(already in evaluation order) into the arrays of the quantities asked for.

Everything else of :mod:`ctrqp.batch` (inputs, ordering, chunking, engines, outputs) only
calls this function. Rows are solved in numba calls over many rows
(:mod:`ctrqp.mechanics.sweep`: the unloaded rows of a cold solve, and with ``start="warm"``
the runs of a chain that chord or Newton iterations finish), each with the same bits as
:func:`~ctrqp.mechanics.shooting.solve_shape` alone; the rows those leave (loaded cold rows,
no convergence, unstable equilibria) row by row through
:func:`~ctrqp.mechanics.shooting.solve_shape`. The quantities come from
:func:`ctrqp.derivatives.kinematics_at` and :mod:`ctrqp.manipulability` (through
:data:`~ctrqp.batch.quantities.QUANTITIES`); in a map of the second order, the kinematics of
the rows whose cold solve kept its first pass come from one call over the chunk
(:func:`ctrqp.derivatives.tip_sets`, the same bits).

A cold map of quantities of :data:`ARC_QUANTITIES` alone (the tip frame, ``J`` and the VMIs)
takes its unloaded rows without the full model: those that nothing twists (no two curved
sections overlap) in closed form (:mod:`ctrqp.mechanics.arcs`: circular arcs, no
integration, residual 0: that equilibrium is unique and stable; ``J`` the derivative of the
chain), the twisted ones from the problem reduced to torsion
(:func:`ctrqp.mechanics.unloaded.twisted_rows`: its Newton, one integration that carries the
frame -- and its columns along ``q`` for ``J`` --, and its Jacobi test, which has the full
test's index); rows that the reduced problem does not solve or finds no stable equilibrium
for go on to the full model. Those rows agree with the cold solve to its integration error
or its tolerance, not bit for bit: on random samples of the paper robot the closed-form tips
within 1.9e-11 m and frames within 2.8e-10, the reduced ones (helices on their segments with
one curved tube or none) within 2.6e-11 m and 3.6e-10 (``Samples(robot, 2000, 0)``), ``J``
within 5.4e-11 relative (2.1e-9 on the two-tube robot); tested to 1e-10 m, 1e-9 and 1e-8.

Starts (``start``):

``"cold"`` (default)
    every row is solved cold, exactly as ``robot.solve(q, w)`` alone would (the same
    kernels with the same arguments, so the same bits): the equilibrium of each row does not
    depend on its neighbours.
``"warm"``
    each row is warm-started from the previous row of its chain (``chain_starts`` marks the
    first row of each chain, solved cold). A warm start is kept when it converged by chord
    or Newton iterations on an elastically stable equilibrium; otherwise the row is solved
    cold, and where the cold solve's equilibrium differs from the warm one the row holds the
    cold values with the status ``branch``. A warm start that lands on another *stable*
    equilibrium than the cold solve (the multi-stable parts of the joint space) is not
    detected: measured on the paper robot, unloaded, 2 rows in 2000 random samples
    (``Samples(robot, 2000, 0)``, tips more than 1e-9 m from the cold solve's; 29 ``branch``).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from types import SimpleNamespace

import numpy as np

from ctrqp.batch import status as st
from ctrqp.batch.quantities import FIRST, QUANTITIES, SECOND, columns, order_needed
from ctrqp.derivatives import JACOBIAN_ONLY, Hessians, kinematics_at, pair_index, tip_sets
from ctrqp.errors import ConfigurationError, ConvergenceError, CtrqpError, CtrqpWarning
from ctrqp.mechanics.arcs import untwisted_jacobians, untwisted_poses
from ctrqp.mechanics.conjugate import MAX_PHASE_STEP
from ctrqp.mechanics.shape import Shape
from ctrqp.mechanics.shooting import solve_shape, stable_search
from ctrqp.mechanics.stages import MAX_ITER, TOLERANCE, unknown_scale
from ctrqp.mechanics.sweep import cold_shapes, warm_shapes
from ctrqp.mechanics.unloaded import twisted_rows

__all__ = ["ARC_ROW_SECONDS", "ROW_SECONDS", "STARTS", "evaluate_chunk", "row_seconds",
           "same_equilibrium"]

ROW_SECONDS = {0: 7e-4, 1: 9e-4, 2: 1.5e-3}
"""Seconds one row of the full model costs on one core by derivative order (the paper robot,
cold starts, random samples, measured on the shared 2-core machine): what the default chunk
size is computed from (see :func:`row_seconds`)."""

ARC_ROW_SECONDS = {0: 8e-5, 1: 1.3e-4}
"""The same for a cold unloaded map of :data:`ARC_QUANTITIES` alone (``ctrqp bench map
--parts rows``: 0.072 ms a row for the tip, 0.118 ms with J and the VMI)."""

STARTS = ("cold", "warm")
"""The start policies of :func:`evaluate_chunk`."""

WARM_METHODS = ("chord", "newton")
"""Solve methods of a warm start that is kept without a cold check."""

FRAME_ONLY = frozenset({"tip", "rotation"})
"""The quantities of the tip frame (a map of these alone needs no Jacobian)."""

ARC_QUANTITIES = FRAME_ONLY | {"J", "vmi", "oriented_vmi"}
"""Quantities for which a cold map takes the unloaded rows without the full model."""

SAME = 1e-6
"""Two equilibria are the same when their scaled unknowns differ by at most this (1/m)."""


def row_seconds(quantities: Sequence[str], start: str) -> float:
    """The estimated seconds of one row of a map of ``quantities`` (:data:`ROW_SECONDS`, or
    :data:`ARC_ROW_SECONDS` where a cold map needs no full model for its unloaded rows)."""
    order = order_needed(quantities)
    if start == "cold" and ARC_QUANTITIES.issuperset(quantities):
        return ARC_ROW_SECONDS[order]
    return ROW_SECONDS[order]


def same_equilibrium(robot, a: Shape, b: Shape) -> bool:
    """Whether the shapes ``a`` and ``b`` of one configuration are the same equilibrium:
    their scaled shooting unknowns ``y_u(0)`` agree to :data:`SAME`."""
    return bool(np.max(np.abs(unknown_scale(robot) * (a.y_u0 - b.y_u0))) <= SAME)


def _solve(robot, q, w, prev: Shape | None, start: str) -> tuple[Shape, int]:
    """The row's shape and its status (``ok`` or ``branch``; ``unstable`` is set later)."""
    if start == "cold" or prev is None:
        return solve_shape(robot, q, w, check_stability=False), st.OK
    try:
        warm: Shape | None = solve_shape(robot, q, w, guess=prev, fallbacks=False)
    except ConvergenceError:
        warm = None
    if warm is not None and warm.method in WARM_METHODS and warm.stable:
        return warm, st.OK
    cold = solve_shape(robot, q, w, check_stability=False)
    if warm is None or same_equilibrium(robot, warm, cold):
        return cold, st.OK
    return cold, st.BRANCH


def _wanted(names: Sequence[str]) -> Hessians:
    """What ``hessians`` a map of ``names`` that needs the second order asks for."""
    return True if "dC" in names else JACOBIAN_ONLY


def _fill(out: dict, i: int, names: Sequence[str], shape: Shape, kin,
          directions: Mapping[str, np.ndarray]) -> bool:
    """Write the quantities of row ``i`` from its ``shape`` and tip kinematics ``kin``;
    False when one of them failed (left NaN)."""
    ok = True
    for name in names:
        try:
            out[name][i] = QUANTITIES[name].compute(shape, kin, directions.get(name))
        except CtrqpError:
            ok = False
    return ok


def _kept_kinematics(robot, shapes: Mapping[int, tuple[Shape, tuple]], names: Sequence[str]
                     ) -> dict:
    """The tip kinematics of the rows ``{row: (shape, first pass)}`` (the first pass its solve
    kept, :meth:`Shape.first_pass`) of a map of the second order, in one numba call
    (:func:`ctrqp.derivatives.tip_sets`: the same bits as :func:`kinematics_at` row by
    row), as ``{row: kin}`` with the attributes the quantities read."""
    rows = list(shapes)
    if not rows:
        return {}
    nq = robot.dof
    m2 = nq + 6 if _wanted(names) is True else nq
    got = [shapes[i][0] for i in rows]
    kept = [shapes[i][1] for i in rows]
    J, C, Jp, Cp, dJ, dC = tip_sets(
        robot.tube_table, np.array([g.q for g in got]), np.array([g.wrench for g in got]),
        np.array([g.y_u0 for g in got]), np.array([k[0] for k in kept]),
        np.array([k[1] for k in kept]), robot.max_step, pair_index(nq, m2), m2)
    return {i: SimpleNamespace(J=J[k], C=C[k], Jp=Jp[k], Cp=Cp[k], dJ=dJ[k],
                               dC=dC[k] if m2 > nq else None) for k, i in enumerate(rows)}


def _write(robot, out: dict, solved: Mapping[int, tuple[Shape, int]], names: Sequence[str],
           directions: Mapping[str, np.ndarray]) -> None:
    """Write the quantities, status and residual of the solved rows ``{row: (shape, code)}``:
    in a map of the second order the rows whose solve kept its first pass in one call
    (:func:`_kept_kinematics`), the others row by row (:func:`kinematics_at`)."""
    order = order_needed(names)
    batched = _kept_kinematics(robot, {i: (shape, kept) for i, (shape, _) in solved.items()
                                       if (kept := shape.first_pass) is not None}, names) \
        if order == SECOND else {}
    for i, (shape, code) in solved.items():
        kin = batched.get(i)
        if kin is None and order >= FIRST:
            kin = kinematics_at(shape, hessians=_wanted(names) if order == SECOND else False)
        if not _fill(out, i, names, shape, kin, directions):
            code = st.QUANTITY_FAILED
        elif code == st.OK and not shape.stable:
            code = st.UNSTABLE
        out["status"][i], out["residual"][i] = code, shape.residual


def _empty(names: Sequence[str], n: int, m: int) -> dict[str, np.ndarray]:
    out = {}
    for name, (shape, dtype) in columns(names, n).items():
        fill = np.nan if dtype.kind == "f" else 0
        out[name] = np.full((m, *shape), fill, dtype=dtype)
    return out


def _checks(robot, qs, wrenches) -> np.ndarray:
    """The :func:`_check` codes of every row: rows strictly inside the joint-space polytope
    (:attr:`~ctrqp.description.RobotDescription.joint_space`, ``gamma_min >= 0``: then
    ``check_q(q, strict=True)`` accepts them) at once, the others row by row."""
    codes = np.zeros(len(qs), dtype=np.int8)
    space = robot.joint_space
    finite = np.isfinite(qs).all(axis=1) & np.isfinite(wrenches).all(axis=1)
    inside = np.zeros(len(qs), dtype=bool)
    inside[finite] = np.all(qs[finite] @ space.G.T < space.c, axis=1)
    for i in np.flatnonzero(~inside):
        codes[i] = _check(robot, qs[i], wrenches[i])
    return codes


def _check(robot, q, w) -> int:
    """``ok``, ``invalid`` (NaN / inf) or ``outside`` (not in the joint space) for one row."""
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(w))):
        return st.INVALID
    try:
        robot.check_q(q, strict=True)
    except ConfigurationError:
        return st.OUTSIDE
    return st.OK


def _without_model(robot, qs, unloaded, out, names, start, directions) -> np.ndarray:
    """Write the unloaded rows ``unloaded`` that need no full model where the map asks only
    for quantities of :data:`ARC_QUANTITIES` (see the module notes); the rows written."""
    if start != "cold" or not ARC_QUANTITIES.issuperset(names) or not np.any(unloaded):
        return np.zeros(len(qs), dtype=bool)
    tp = robot.tube_table
    jacobian = not FRAME_ONLY.issuperset(names)
    if jacobian:
        closed, tips, rotations, J, Jp = untwisted_jacobians(tp, qs, unloaded)
    else:
        closed, tips, rotations = untwisted_poses(tp, qs, unloaded)
    reduced, t2, r2, J2, Jp2, res2 = twisted_rows(tp, qs, unloaded & ~closed, robot.max_step,
                                                  TOLERANCE, MAX_ITER, 20, MAX_PHASE_STEP, 8,
                                                  jacobian)
    tips[reduced], rotations[reduced] = t2[reduced], r2[reduced]
    residuals = np.where(reduced, res2, 0.0)
    closed = closed | reduced
    failed = np.zeros(len(qs), dtype=bool)
    if jacobian:
        J[reduced], Jp[reduced] = J2[reduced], Jp2[reduced]
    for i in np.flatnonzero(closed) if jacobian else ():
        kin = SimpleNamespace(J=J[i], Jp=Jp[i])
        for name in set(names) - FRAME_ONLY:
            try:
                out[name][i] = QUANTITIES[name].compute(None, kin, directions.get(name))
            except CtrqpError:
                failed[i] = True
    for name, values in (("tip", tips), ("rotation", rotations)):
        if name in out:
            out[name][closed] = values[closed]
    out["status"][closed] = np.where(failed[closed], st.QUANTITY_FAILED, st.OK)
    out["residual"][closed] = residuals[closed]
    return closed


def _presolved(robot, qs, todo, chain, start, order) -> list[Shape | None]:
    """The unloaded rows ``todo`` whose cold solve starts with an unloaded Newton (with
    ``start="warm"`` the first of a chain) solved in one call (:func:`cold_shapes`, keeping
    the first pass of the kinematics of ``order``)."""
    if start == "warm":
        todo = todo & chain
    if not np.any(todo):
        return [None] * len(qs)
    return cold_shapes(robot, qs, todo, first=order >= FIRST)


def evaluate_chunk(robot, qs: np.ndarray, wrenches: np.ndarray, quantities: Sequence[str], *,
                   directions: Mapping[str, np.ndarray] | None = None,
                   chain_starts: np.ndarray | None = None,
                   start: str = "cold") -> dict[str, np.ndarray]:
    """Evaluate the rows ``qs`` (m x 2n, in evaluation order) under ``wrenches`` (m x 6).

    ``quantities`` are names of :data:`~ctrqp.batch.quantities.QUANTITIES` (validated by the
    caller), ``directions`` the unit directions of the oriented ones, ``chain_starts`` (m,)
    marks the rows that begin a warm-start chain (default: the first row only) and
    ``start`` is ``"cold"`` or ``"warm"`` (see the module notes). Returns ``{column: (m,
    ...) array}`` with the quantities, ``status``, ``converged`` and ``residual`` of
    :func:`~ctrqp.batch.quantities.columns`; no row is dropped and a failed row is NaN only
    where its status says so (:mod:`ctrqp.batch.status`).
    """
    m = len(qs)
    names = tuple(quantities)
    out = _empty(names, robot.n, m)
    order = order_needed(names)
    dirs = dict(directions or {})
    chain = np.zeros(m, dtype=bool) if chain_starts is None else np.array(chain_starts, bool)
    chain[:1] = True
    checks = _checks(robot, qs, wrenches)
    unloaded = (checks == st.OK) & ~np.any(wrenches != 0.0, axis=1)
    closed = _without_model(robot, qs, unloaded, out, names, start, dirs)
    presolved = _presolved(robot, qs, unloaded & ~closed, chain, start, order)
    stops = chain | (checks != st.OK)
    tried = np.full(m, start != "warm")
    prev: Shape | None = None
    solved: dict[int, tuple[Shape, int]] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CtrqpWarning)  # stability is a column, not a warning
        for i in range(m):
            if chain[i] or checks[i] != st.OK:
                prev = None
            if checks[i] != st.OK:
                out["status"][i] = checks[i]
                continue
            if closed[i]:
                continue
            if presolved[i] is None and prev is not None and not tried[i]:
                j = i + 1 + int(np.argmax(np.r_[chain[i + 1:], True]))  # the chain's end
                run = warm_shapes(robot, qs[i:j], wrenches[i:j], stops[i:j], prev)
                presolved[i:i + len(run)] = run
                tried[i:i + len(run) + 1] = True  # the row that ends the run: row by row
            shape, code = presolved[i], st.OK
            try:
                if shape is None:
                    shape, code = _solve(robot, qs[i], wrenches[i], prev, start)
                elif not shape.stable:  # a cold row's unstable first equilibrium: stage 8
                    shape = stable_search(robot, qs[i], wrenches[i], shape)
            except ConvergenceError as exc:
                out["status"][i], out["residual"][i], prev = st.NO_EQUILIBRIUM, exc.residual, None
                continue
            solved[i], prev = (shape, code), shape
        _write(robot, out, solved, names, dirs)
    out["converged"][:] = st.converged(out["status"])
    return out
