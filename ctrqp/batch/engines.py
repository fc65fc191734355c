"""Engines that run the chunks of a batch: in this process (``"serial"``), on local
processes (the default), or on a Dask cluster (:mod:`ctrqp.batch.dask_engine`).

An engine's :meth:`map` takes the shared :class:`Job` and the chunk parts and yields
``(k, result)`` once per part, in completion order; a part whose worker died is run again
(at most :data:`RETRIES` times), and a part that finished is never yielded twice.

Local processes run one thread each (``NUMBA_NUM_THREADS`` and the BLAS thread counts set to 1
in their environment) and evaluate the job's first rows
(:data:`~ctrqp.batch.runner.WARM_ROWS`) before the first chunk. They are forked from this
process where that is safe -- on Linux, while this process runs a single thread (no
progress-bar monitor, Dask client or notebook kernel threads whose locks a child could
inherit held) -- after it has evaluated those rows, so that they start with the kernels
those rows need imported and loaded (other kernels are loaded where rows need them);
otherwise they are started with the ``spawn`` method and load the kernels from the shared
on-disk cache (about a second each). See :data:`START_METHODS`.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Iterable, Iterator, Mapping
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

import numpy as np

from ctrqp.batch.inputs import Block
from ctrqp.batch.kernel import evaluate_chunk
from ctrqp.errors import BatchError

__all__ = ["RETRIES", "START_METHODS", "WORKER_ENV", "Job", "LocalEngine", "Parts",
           "SerialEngine", "run_part", "start_method", "warm_worker", "worker_env"]

RETRIES = 3
"""Times a chunk is run again after its worker was lost."""

WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1"}
"""The environment of every worker process: one thread each."""


START_METHODS = ("auto", "fork", "spawn")
"""How :class:`LocalEngine` starts its processes: ``"auto"`` forks where it is safe (Linux, a
single-threaded parent) and spawns otherwise; ``"fork"`` always forks (where the platform can:
the caller answers for the threads of this process); ``"spawn"`` always spawns. ``"auto"``
sees Python threads only: a process whose native libraries run their own thread pools in
the workers' code (an OpenMP-threaded BLAS, say) should ask for ``"spawn"``."""


def _check_start_method(requested: str) -> None:
    if requested not in START_METHODS:
        raise BatchError(f"start_method must be one of {', '.join(START_METHODS)}, got "
                         f"{requested!r}")


def start_method(requested: str = "auto") -> str:
    """The start method ``"fork"`` or ``"spawn"`` that :data:`START_METHODS` entry
    ``requested`` means now."""
    _check_start_method(requested)
    can_fork = "fork" in multiprocessing.get_all_start_methods()
    if requested == "fork" and not can_fork:
        raise BatchError("start_method 'fork': this platform cannot fork processes")
    if requested == "auto":
        single = threading.active_count() == 1
        return "fork" if sys.platform == "linux" and can_fork and single else "spawn"
    return requested


@dataclass(frozen=True)
class Job:
    """What every chunk of one evaluation shares."""

    robot: Any
    quantities: tuple[str, ...]
    directions: Mapping[str, np.ndarray]
    start: str
    with_q: bool

    @property
    def ordered(self) -> bool:
        """Whether chunks visit their segments in nearest-neighbour order: only warm starts
        use it (cold rows do not depend on their neighbours)."""
        return self.start == "warm"


def run_part(job: Job, part) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Evaluate one chunk: ``part`` is a :class:`Block` or ``(source, start, stop)`` to
    generate it from. Returns ``(input rows, arrays)``."""
    block: Block = (part if isinstance(part, Block)
                    else part[0].block(part[1], part[2], job.ordered))
    arrays = evaluate_chunk(job.robot, block.qs, block.wrenches, job.quantities,
                            directions=job.directions, chain_starts=block.chain_starts,
                            start=job.start)
    if job.with_q:
        arrays["q"] = block.qs
    return block.index, arrays


def _random_rows(robot) -> Block:
    """Four random rows of ``robot``, the last two under a tip force."""
    rng = np.random.default_rng(0)
    qs = np.array([robot.random_q(rng) for _ in range(4)])
    wrenches = np.zeros((4, 6))
    wrenches[2:, :3] = [0.02, 0.05, -0.1]
    return Block(np.arange(4), qs, wrenches, np.arange(4) == 0)


def warm_worker(job: Job, sample: Block | None = None) -> int:
    """Load (or compile) the kernels ``job`` needs on the rows ``sample`` (a few of the job's
    own; default: four random rows, two of them loaded) -- a kernel that other rows need is
    loaded where they come -- and return the pid."""
    rows = sample if sample is not None else _random_rows(job.robot)
    evaluate_chunk(job.robot, rows.qs, rows.wrenches, job.quantities, directions=job.directions,
                   chain_starts=rows.chain_starts, start=job.start)
    return os.getpid()


def ignore_interrupts() -> None:
    """A worker leaves Ctrl-C to the parent, which stops it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def worker_env():
    """:data:`WORKER_ENV` in ``os.environ`` while worker processes are started."""
    saved = {k: os.environ.get(k) for k in WORKER_ENV}
    os.environ.update(WORKER_ENV)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class Parts:
    """The parts of a map drawn lazily, with the chunks to run again first; a chunk is run
    again at most :data:`RETRIES` times."""

    def __init__(self, parts: Iterable):
        self.source = enumerate(parts)
        self.again: list[tuple[int, Any]] = []
        self.tries: dict[int, int] = {}
        self.next: tuple[int, Any] | None = next(self.source, None)

    def __bool__(self) -> bool:
        return bool(self.again) or self.next is not None

    def pop(self) -> tuple[int, Any]:
        """The next ``(k, part)`` (only when the parts are not exhausted)."""
        if self.again:
            return self.again.pop()
        item = self.next
        assert item is not None
        self.next = next(self.source, None)
        return item

    def retry(self, k: int, part: Any, why: str = "lost its worker") -> None:
        """Run chunk ``k`` again; :class:`BatchError` after :data:`RETRIES` times."""
        self.tries[k] = self.tries.get(k, 0) + 1
        if self.tries[k] > RETRIES:
            raise BatchError(f"chunk {k} {why} {self.tries[k]} times: giving up")
        self.again.append((k, part))


class SerialEngine:
    """Every chunk in this process, one after the other (no start-up cost)."""

    workers = 1

    def map(self, job: Job, parts: Iterable) -> Iterator[tuple[int, Any]]:
        """``(k, result)`` of each part, in order."""
        for k, part in enumerate(parts):
            yield k, run_part(job, part)

    def stop(self) -> None:
        """Nothing runs in the background."""

    def close(self) -> None:
        """Nothing to release."""

    def describe(self) -> str:
        return "serial (this process)"


class LocalEngine:
    """Chunks on ``workers`` local processes (default: every core), started on first use
    (or :meth:`start`) and kept until :meth:`close`; ``start_method`` see
    :data:`START_METHODS` (the method used is :attr:`method` once started)."""

    def __init__(self, workers: int | None = None, start_method: str = "auto"):
        if workers is not None and (not isinstance(workers, int) or workers < 1):
            raise BatchError(f"workers must be a positive integer, got {workers!r}")
        _check_start_method(start_method)
        self.workers = workers or os.cpu_count() or 1
        self.start_method = start_method
        self.method: str | None = None
        self.pool: cf.ProcessPoolExecutor | None = None
        self.started: set[int] = set()

    def start(self, job: Job, sample: Block | None = None) -> None:
        """Start the workers for ``job`` now (before this process starts other threads, e.g.
        a progress bar's, so that they can be forked), loading the kernels on the rows
        ``sample`` (:func:`warm_worker`)."""
        self._start(job, sample)

    def _start(self, job: Job, sample: Block | None = None) -> cf.ProcessPoolExecutor:
        if self.pool is None:
            before = {p.pid or 0 for p in multiprocessing.active_children()}
            self.method = start_method(self.start_method)
            if self.method == "fork":
                warm_worker(job, sample)  # the children inherit the loaded kernels
            with worker_env():
                self.pool = cf.ProcessPoolExecutor(
                    self.workers, mp_context=multiprocessing.get_context(self.method),
                    initializer=ignore_interrupts)
                warm = [self.pool.submit(warm_worker, job, sample)
                        for _ in range(self.workers)]
            try:
                for fut in warm:
                    fut.result()
            except Exception as exc:
                self.stop()
                raise BatchError(
                    f"the local worker processes failed to start ({exc!r}); a script that uses "
                    "them needs the `if __name__ == \"__main__\":` guard (spawn start "
                    "method)") from exc
            self.started = {p.pid or 0 for p in multiprocessing.active_children()} - before
        return self.pool

    def pids(self) -> list[int]:
        """Process ids of the running workers."""
        alive = {p.pid or 0 for p in multiprocessing.active_children()}
        return sorted(self.started & alive)

    def map(self, job: Job, parts: Iterable) -> Iterator[tuple[int, Any]]:
        """``(k, result)`` as chunks finish; a pool broken by a lost worker is restarted
        and its unfinished chunks are run again. Parts are drawn lazily."""
        todo = Parts(parts)
        running: dict[cf.Future, tuple[int, Any]] = {}
        while todo or running:
            pool = self._start(job)
            try:
                with worker_env():
                    while todo and len(running) < 2 * self.workers:
                        k, part = todo.pop()
                        try:
                            running[pool.submit(run_part, job, part)] = (k, part)
                        except BrokenProcessPool:
                            todo.retry(k, part)
                            raise
                done, _ = cf.wait(running, timeout=0.5, return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    k, _ = running[fut]
                    result = fut.result()  # BrokenProcessPool where its worker died
                    del running[fut]
                    yield k, result
            except BrokenProcessPool:
                for fut, (k, part) in list(running.items()):
                    if not (fut.done() and fut.exception() is None):
                        todo.retry(k, part)  # finished ones are yielded on the next wait
                        del running[fut]
                self.stop()

    def stop(self) -> None:
        """Stop the workers now (pending chunks are dropped)."""
        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)
            for p in multiprocessing.active_children():
                if p.pid in self.started:
                    p.terminate()
            self.pool = None

    def close(self) -> None:
        """Release the workers."""
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None

    def describe(self) -> str:
        method = f", {self.method}" if self.method else ""
        return f"local processes ({self.workers} workers, one thread each{method})"
