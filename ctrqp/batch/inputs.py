"""What a batch evaluates: rows of joint vectors (an array, a grid or seeded random
samples), cut into fixed segments that are ordered for warm starts.

The evaluation order is fixed by the input alone, never by the chunk size or the engine:
the rows are cut into segments of :data:`SEGMENT` consecutive rows (the last one shorter),
every chunk holds whole segments, and each segment is one warm-start chain whose first row
is solved cold. Within a segment, rows of an array or of random samples are visited in
greedy nearest-neighbour order (from the segment's first row, in the scaled coordinates
``cos alpha_i, sin alpha_i, beta_i / 0.1 m``); grid rows follow the grid lines (a
boustrophedon: the fastest axis runs back and forth, so consecutive rows are one grid step
apart). Each block reports the input row of every evaluated row, and results go back to it.
A cold evaluation, whose rows do not depend on their neighbours, asks for blocks without the
nearest-neighbour order (``ordered=False``: the same results, without the cost of the tour).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ctrqp.errors import BatchError, ConfigurationError
from ctrqp.robot import Robot

__all__ = ["SEGMENT", "ArrayRows", "Block", "Grid", "Samples", "as_rows", "check_wrenches",
           "nearest_neighbour_order", "snake_index"]

SEGMENT = 16
"""Rows per warm-start chain; chunk sizes are multiples of it."""

BETA_SCALE = 0.1
"""Length (m) that scales the translations against the rotations in the ordering."""


@dataclass(frozen=True)
class Block:
    """Rows ``[start, stop)`` of an input in evaluation order: ``index`` (the input row of
    each), ``qs``, ``wrenches`` and ``chain_starts`` (the first row of each segment)."""

    index: np.ndarray
    qs: np.ndarray
    wrenches: np.ndarray
    chain_starts: np.ndarray


def nearest_neighbour_order(qs: np.ndarray) -> np.ndarray:
    """Greedy nearest-neighbour tour of the rows of ``qs`` from row 0 (deterministic; ties
    go to the lower row; rows with NaN come last, in their order)."""
    _m, _dof = qs.shape
    finite = np.all(np.isfinite(qs), axis=1)
    rows = np.flatnonzero(finite)
    if rows.size < 2:
        return np.concatenate([rows, np.flatnonzero(~finite)])
    alpha, beta = qs[rows, 0::2], qs[rows, 1::2]
    X = np.hstack([np.cos(alpha), np.sin(alpha), beta / BETA_SCALE])
    left = np.ones(rows.size, dtype=bool)
    tour = [0]
    left[0] = False
    D = np.sum((X[:, None, :] - X[None, :, :]) ** 2, axis=2)
    for _ in range(rows.size - 1):
        d = np.where(left, D[tour[-1]], np.inf)
        j = int(np.argmin(d))
        tour.append(j)
        left[j] = False
    return np.concatenate([rows[tour], np.flatnonzero(~finite)])


def _order(qs: np.ndarray, ordered: bool) -> np.ndarray:
    """The visiting order of a segment: :func:`nearest_neighbour_order` or the input's."""
    return nearest_neighbour_order(qs) if ordered else np.arange(len(qs))


def snake_index(p: np.ndarray, sizes: Sequence[int]) -> np.ndarray:
    """Multi-indices (len(p) x axes) of the positions ``p`` along a boustrophedon of a grid
    of ``sizes`` (last axis fastest): the reflected mixed-radix Gray code, so consecutive
    positions differ by one step along one axis."""
    p = np.asarray(p, dtype=np.int64)
    out = np.empty((p.size, len(sizes)), dtype=np.int64)
    block = int(np.prod(sizes))
    for k, size in enumerate(sizes):
        stride = block // size
        digit = (p // stride) % size
        sweeps = p // block
        out[:, k] = np.where(sweeps % 2 == 0, digit, size - 1 - digit)
        block = stride
    return out


def check_wrenches(wrenches: ArrayLike | None, n_rows: int) -> np.ndarray:
    """``(6,)`` for one wrench of every row (zeros for ``None``) or ``(N, 6)``; refuses other
    shapes and non-numbers with :class:`BatchError` (NaN rows are marked, not refused)."""
    if wrenches is None:
        return np.zeros(6)
    try:
        w = np.asarray(wrenches, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise BatchError(f"wrenches must be numbers: {exc}") from None
    if w.shape != (6,) and w.shape != (n_rows, 6):
        raise BatchError(f"wrenches must be None, (6,) or ({n_rows}, 6) [F, L] rows, got shape "
                         f"{w.shape}")
    return w


class ArrayRows:
    """Rows of an ``N x 2n`` array of joint vectors with their wrenches."""

    def __init__(self, robot: Robot, qs: ArrayLike, wrenches: ArrayLike | None = None):
        try:
            arr = np.asarray(qs, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise BatchError(f"qs must be an N x {robot.dof} array of numbers: {exc}") from None
        if arr.ndim != 2 or arr.shape[1] != robot.dof:
            raise BatchError(f"qs must be an N x {robot.dof} array [alpha_1, beta_1, ...] "
                             f"for {robot.n} tubes, got shape {arr.shape}")
        self.qs = arr
        self.wrenches = check_wrenches(wrenches, len(arr))
        self.size = len(arr)

    def block(self, start: int, stop: int, ordered: bool = True) -> Block:
        """The rows ``[start, stop)`` (``start`` a multiple of :data:`SEGMENT`); each segment in
        nearest-neighbour order, or in input order without ``ordered``."""
        index, chains = [], []
        for a in range(start, stop, SEGMENT):
            b = min(a + SEGMENT, stop)
            index.append(a + _order(self.qs[a:b], ordered))
            chains.append(np.arange(b - a) == 0)
        idx = np.concatenate(index) if index else np.zeros(0, dtype=np.int64)
        if self.wrenches.ndim == 2:
            w = self.wrenches[idx]
        else:
            w = np.broadcast_to(self.wrenches, (len(idx), 6))
        return Block(idx, self.qs[idx], w,
                     np.concatenate(chains) if chains else np.zeros(0, dtype=bool))


def raw_q(robot: Robot, alpha: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """The joint vector of base rotations ``alpha`` and exposed lengths ``gamma`` without any
    check (a grid point outside the joint space keeps its coordinates and is marked
    ``outside`` by the evaluation); :meth:`Robot.q_from` where it is valid."""
    try:
        return robot.q_from(alpha, gamma)
    except ConfigurationError:
        q = np.empty(robot.dof)
        q[0::2] = alpha
        q[1::2] = np.cumsum(gamma[::-1])[::-1] - robot.lengths
        return q


@dataclass(frozen=True)
class Grid:
    """A grid over base rotations and exposed lengths: ``axes`` holds the values of
    ``alpha_1, gamma_1, alpha_2, gamma_2, ...`` (rad, m; one value for a fixed axis). Rows
    are visited along the grid lines (:func:`snake_index`); ``wrench`` applies to all."""

    robot: Robot
    axes: tuple[np.ndarray, ...]
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))

    @property
    def sizes(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes)

    @property
    def size(self) -> int:
        return int(np.prod(self.sizes))

    def block(self, start: int, stop: int, ordered: bool = True) -> Block:
        """The grid positions ``[start, stop)`` (the row of position ``p`` is ``p``; along the
        grid lines, ``ordered`` or not: that order costs nothing)."""
        idx = np.arange(start, stop, dtype=np.int64)
        digits = snake_index(idx, self.sizes)
        values = np.column_stack([a[digits[:, k]] for k, a in enumerate(self.axes)])
        qs = np.array([raw_q(self.robot, v[0::2], v[1::2]) for v in values]).reshape(-1, len(
            self.axes))
        return Block(idx, qs, np.broadcast_to(self.wrench, (len(idx), 6)),
                     (idx - start) % SEGMENT == 0)


@dataclass(frozen=True)
class Samples:
    """``count`` random joint vectors of the joint space (:meth:`Robot.random_q` with the
    optional ``alpha_range`` / ``gamma_range``). Segment ``j`` draws its rows from
    ``numpy.random.default_rng([seed, j])``, so any block is generated alone and the set
    does not depend on the chunking."""

    robot: Robot
    count: int
    seed: int = 0
    alpha_range: tuple[float, float] = (-np.pi, np.pi)
    gamma_range: tuple[float, float] | None = None
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))

    @property
    def size(self) -> int:
        return self.count

    def block(self, start: int, stop: int, ordered: bool = True) -> Block:
        """The samples ``[start, stop)`` (``start`` a multiple of :data:`SEGMENT`); each
        segment in nearest-neighbour order, or in the order drawn without ``ordered``."""
        index, qs, chains = [], [], []
        for a in range(start, stop, SEGMENT):
            b = min(a + SEGMENT, stop)
            rng = np.random.default_rng([self.seed, a // SEGMENT])
            seg = self.robot.random_qs(rng, b - a, gamma_range=self.gamma_range,
                                       alpha_range=self.alpha_range)
            order = _order(seg, ordered)
            index.append(a + order)
            qs.append(seg[order])
            chains.append(np.arange(b - a) == 0)
        idx = np.concatenate(index)
        return Block(idx, np.vstack(qs), np.broadcast_to(self.wrench, (len(idx), 6)),
                     np.concatenate(chains))


def as_rows(robot: Robot, qs, wrenches: ArrayLike | None = None) -> ArrayRows | Grid | Samples:
    """``qs`` as a row source: a :class:`Grid` or :class:`Samples` as given (``wrenches``
    must then be ``None``: they carry their own), else an :class:`ArrayRows`."""
    if isinstance(qs, (Grid, Samples)):
        if wrenches is not None:
            raise BatchError("a Grid or Samples carries its own wrench: pass wrenches=None")
        return qs
    return ArrayRows(robot, qs, wrenches)
