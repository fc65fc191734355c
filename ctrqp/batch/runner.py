"""Running a batch: engines by name, chunk sizes, the loop that sends chunks to an engine and
writes their rows, progress, and Ctrl-C.

:func:`evaluate` returns arrays in memory, :func:`stream` writes them to a file chunk by
chunk (:class:`~ctrqp.batch.sinks.FileSink`); both put every row back at its input row.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ctrqp.batch.engines import Job, LocalEngine, SerialEngine
from ctrqp.batch.inputs import SEGMENT, ArrayRows, Grid, Samples, as_rows
from ctrqp.batch.kernel import ROW_SECONDS, STARTS, row_seconds
from ctrqp.batch.quantities import check_quantities, columns, order_needed
from ctrqp.batch.sinks import FileSink, MemorySink
from ctrqp.batch.status import STATUS_NAMES
from ctrqp.errors import BatchError, BatchInterrupted
from ctrqp.robot import Robot

__all__ = ["CHUNK_SECONDS", "WARM_ROWS", "chunk_size", "evaluate", "resolve_engine", "stream"]

CHUNK_SECONDS = 0.5
"""Work per chunk aimed at by the default chunk size (s, on one core)."""

WARM_ROWS = 8
"""The first rows of a map, on which the local workers load their kernels before the first
chunk (:func:`~ctrqp.batch.engines.warm_worker`): only what such rows need is loaded up
front (a tip map of unloaded rows does not load the full model's solver)."""

Progress = bool | Callable[[int, int], None]


def resolve_engine(engine) -> tuple[Any, bool]:
    """``(engine object, owned)``: ``None`` / ``"local"`` (a process per core), an integer
    (that many local processes), ``"serial"`` (this process), ``"dask"`` (a Dask
    ``LocalCluster`` sized to the machine), a scheduler address (``"tcp://host:port"``), a
    :class:`distributed.Client`, or an engine object (used as given, not closed)."""
    if engine is None or engine == "local":
        return LocalEngine(), True
    if isinstance(engine, bool):
        raise BatchError(f"unknown engine {engine!r}")
    if isinstance(engine, int):
        return LocalEngine(engine), True
    if engine == "serial":
        return SerialEngine(), True
    if isinstance(engine, str) and (engine == "dask" or "://" in engine):
        from ctrqp.batch.dask_engine import DaskEngine

        return (DaskEngine() if engine == "dask" else DaskEngine(address=engine)), True
    if hasattr(engine, "map") and hasattr(engine, "stop"):
        return engine, False
    if type(engine).__name__ == "Client" and hasattr(engine, "submit"):
        from ctrqp.batch.dask_engine import DaskEngine

        return DaskEngine(engine), True  # owns the wrapper, not the client
    raise BatchError(f"unknown engine {engine!r} (None, 'local', a number of processes, "
                     "'serial', 'dask', 'tcp://host:port', a distributed.Client)")


def chunk_size(rows: int, workers: int, order: int, chunk: int | None = None, *,
               seconds: float | None = None) -> int:
    """Rows per chunk: ``chunk`` or about :data:`CHUNK_SECONDS` of work at ``seconds`` a row
    (default :data:`~ctrqp.batch.kernel.ROW_SECONDS` of the derivative ``order``; at least four
    chunks per worker where the rows allow), rounded up to a multiple of :data:`SEGMENT` so
    that the results do not depend on it."""
    if chunk is not None:
        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
            raise BatchError(f"chunk must be a positive number of rows, got {chunk!r}")
        size = chunk
    else:
        size = max(1, int(CHUNK_SECONDS / (ROW_SECONDS[order] if seconds is None else seconds)))
        size = min(size, math.ceil(rows / (4 * workers)) if rows else size)
    return SEGMENT * max(1, math.ceil(size / SEGMENT))


def _parts(rows, size: int, ordered: bool) -> Iterator:
    """The chunks of ``rows``: blocks of an array (``ordered`` for warm starts), the ranges
    of a grid or samples (their workers draw them)."""
    for a in range(0, rows.size, size):
        b = min(a + size, rows.size)
        yield rows.block(a, b, ordered) if isinstance(rows, ArrayRows) else (rows, a, b)


def _bar(progress: Progress, total: int, desc: str):
    if callable(progress) and not isinstance(progress, bool):
        return progress
    if not progress or total == 0:
        return None
    from tqdm.auto import tqdm

    class Bar(tqdm):
        monitor_interval = 0  # no monitor thread: local workers are forked while single-threaded

    bar = Bar(total=total, desc=desc, unit="conf", leave=False, file=sys.stderr)

    def update(done: int, _: int) -> None:
        bar.n = done
        bar.refresh()
        if done >= total:
            bar.close()

    return update


def _run(robot: Robot, rows, job: Job, sink, engine, chunk: int | None, progress: Progress
         ) -> dict[str, Any]:
    """Send the chunks of ``rows`` to ``engine``, write them to ``sink``; a summary."""
    eng, owned = resolve_engine(engine)
    t0 = time.perf_counter()
    described = ""
    done = 0
    counts = np.zeros(len(STATUS_NAMES), dtype=np.int64)
    try:
        size = chunk_size(rows.size, eng.workers, order_needed(job.quantities), chunk,
                          seconds=row_seconds(job.quantities, job.start))
        dashboard = getattr(eng, "dashboard", None)
        if dashboard and progress is not False:
            print(f"ctrqp: Dask dashboard at {dashboard}", file=sys.stderr)
        start = getattr(eng, "start", None)
        if start is not None:  # workers first, then the progress bar (see LocalEngine)
            start(job, rows.block(0, min(rows.size, WARM_ROWS), job.ordered) if rows.size
                  else None)
        described = eng.describe()
        update = _bar(progress, rows.size, "batch")
        seen: set[int] = set()
        for k, (index, arrays) in eng.map(job, _parts(rows, size, job.ordered)):
            if k in seen:
                continue  # never written twice
            seen.add(k)
            sink.write(index, arrays)
            counts += np.bincount(arrays["status"], minlength=len(STATUS_NAMES))
            done += len(index)
            if update is not None:
                update(done, rows.size)
    except KeyboardInterrupt:
        eng.stop()
        raise BatchInterrupted(f"interrupted after {done} of {rows.size} rows: the finished "
                               "chunks are kept", results=sink.close(complete=False)) from None
    finally:
        if owned:
            eng.close()
    return {"rows": rows.size, "seconds": time.perf_counter() - t0, "chunk": size,
            "engine": described, "status": {STATUS_NAMES[k]: int(c)
                                                 for k, c in enumerate(counts) if c}}


def _job(robot: Robot, quantities, directions, start: str, with_q: bool) -> Job:
    if not isinstance(robot, Robot):
        raise BatchError(f"robot must be a ctrqp Robot, got {type(robot).__name__}")
    if start not in STARTS:
        raise BatchError(f"start must be one of {STARTS}, got {start!r}")
    names, dirs = check_quantities(quantities, directions)
    return Job(robot, names, dirs, start, with_q)


def evaluate(robot: Robot, qs: ArrayLike | Grid | Samples, wrenches: ArrayLike | None = None,
             quantities: Sequence[str] | str = ("tip",), *, engine=None, chunk: int | None = None,
             progress: Progress = True, directions: Mapping[str, ArrayLike] | None = None,
             start: str = "cold") -> dict[str, np.ndarray]:
    """Evaluate ``quantities`` (:data:`~ctrqp.batch.quantities.QUANTITIES`) at every row of
    ``qs`` (N x 2n, or a :class:`~ctrqp.batch.inputs.Grid` / :class:`~ctrqp.batch.inputs.
    Samples`) under ``wrenches`` (``None``, one ``(6,)`` or ``(N, 6)``).

    Returns ``{name: (N, ...) array}`` with the quantities, ``status`` (int8, see
    :mod:`ctrqp.batch.status`), ``converged`` and ``residual``, in input row order (grids and
    samples: their own row order, with ``q``). ``engine``: see :func:`resolve_engine`;
    ``chunk``: rows per chunk (default about 0.5 s of work); ``progress``: a bar on stderr,
    or a ``callback(done, total)``; ``directions``: ``{"oriented_vmi": rho,
    "oriented_cmi": nu}`` (3-vectors); ``start``: ``"cold"`` or ``"warm"``
    (:mod:`ctrqp.batch.kernel`). A Ctrl-C stops the workers and raises
    :class:`~ctrqp.errors.BatchInterrupted` carrying the finished rows.
    """
    rows = as_rows(robot, qs, wrenches)
    job = _job(robot, quantities, directions, start, not isinstance(rows, ArrayRows))
    sink = MemorySink(columns(job.quantities, robot.n, robot.dof, job.with_q), rows.size)
    _run(robot, rows, job, sink, engine, chunk, progress)
    return sink.close()


def stream(robot: Robot, qs: ArrayLike | Grid | Samples, path: str | Path,
           wrenches: ArrayLike | None = None, quantities: Sequence[str] | str = ("tip",), *,
           engine=None, chunk: int | None = None, progress: Progress = True,
           directions: Mapping[str, ArrayLike] | None = None, start: str = "cold",
           meta: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """:func:`evaluate`, written chunk by chunk to ``path`` (``.npz`` or ``.parquet``, with
    ``q``, and ``meta`` stored beside the arrays) so that the memory stays flat in N.
    Returns a summary: rows, seconds, chunk, engine and the rows per status."""
    rows = as_rows(robot, qs, wrenches)
    job = _job(robot, quantities, directions, start, True)
    info = {"robot": robot.name, "quantities": list(job.quantities), "start": start,
            "status_names": list(STATUS_NAMES),
            "directions": {k: v.tolist() for k, v in job.directions.items()}, **(meta or {})}
    sink = FileSink(path, columns(job.quantities, robot.n, robot.dof, True), rows.size, info)
    summary = _run(robot, rows, job, sink, engine, chunk, progress)
    summary["path"] = sink.close()
    return summary

