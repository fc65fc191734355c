"""The Dask engine: chunks of a batch on a ``dask.distributed`` cluster.

``DaskEngine(client)`` uses a given :class:`distributed.Client`; ``DaskEngine()`` starts a
:class:`distributed.LocalCluster` sized to the machine (one process per core, one thread
each, the worker environment of :data:`ctrqp.batch.engines.WORKER_ENV`) and
``DaskEngine(address="tcp://host:8786")`` connects to a running scheduler (refused within
:data:`CONNECT_TIMEOUT` with a :class:`~ctrqp.errors.SchedulerError`). The dashboard address
is :attr:`DaskEngine.dashboard`.

The job (robot, quantities) is scattered to every worker once; at most
:data:`IN_FLIGHT` chunks per worker are submitted at a time, so results never pile up.
When a worker is lost the scheduler runs its chunks again elsewhere; a chunk whose task
still failed (``KilledWorker`` after repeated losses, a network error) is submitted again,
at most :data:`~ctrqp.batch.engines.RETRIES` times. Every chunk is yielded exactly once.

For a real cluster: start the workers with ``--nthreads 1`` (numba kernels are
single-threaded here: a process per core) and ``NUMBA_NUM_THREADS=1``, install ctrqp with
the same numba and NumPy on every worker (results are bitwise identical only on the same
build and CPU family), and give each worker a few hundred MB.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterable, Iterator
from typing import Any

from ctrqp.batch.engines import WORKER_ENV, Job, Parts, run_part
from ctrqp.errors import SchedulerError

__all__ = ["CONNECT_TIMEOUT", "IN_FLIGHT", "DaskEngine"]

CONNECT_TIMEOUT = 10.0
"""Seconds to reach a scheduler before giving up."""

IN_FLIGHT = 3
"""Chunks per worker submitted ahead."""


def _distributed():
    try:
        import distributed
    except ImportError as exc:
        raise SchedulerError("the Dask engine needs the distributed extra: pip install -e "
                             "\".[distributed]\"") from exc
    return distributed


class DaskEngine:
    """Chunks on a Dask cluster (see the module notes)."""

    def __init__(self, client=None, *, address: str | None = None,
                 workers: int | None = None):
        dd = _distributed()
        self.cluster = None
        self.owned = client is None
        if client is not None:
            self.client = client
        elif address is not None:
            try:
                self.client = dd.Client(address, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError, ValueError) as exc:
                raise SchedulerError(f"cannot reach the Dask scheduler at {address!r} within "
                                     f"{CONNECT_TIMEOUT:g} s: {exc}") from exc
        else:
            n = workers or os.cpu_count() or 1
            self.cluster = dd.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=":0", env=dict(WORKER_ENV))
            self.client = dd.Client(self.cluster)
        self.running: dict = {}

    @property
    def dashboard(self) -> str | None:
        """The dashboard's address (``None`` without bokeh)."""
        return self.client.dashboard_link

    @property
    def workers(self) -> int:
        """Worker threads of the cluster now."""
        return max(1, sum(self.client.nthreads().values()))

    def map(self, job: Job, parts: Iterable) -> Iterator[tuple[int, Any]]:
        """``(k, result)`` as chunks finish (see the module notes on retries)."""
        dd = _distributed()
        token = uuid.uuid4().hex[:8]
        shared = self.client.scatter(job, broadcast=True, hash=False)
        todo = Parts(parts)
        running = self.running = {}
        pending = dd.as_completed()
        limit = IN_FLIGHT * self.workers

        def submit_more() -> None:
            while todo and len(running) < limit:
                k, part = todo.pop()
                fut = self.client.submit(run_part, shared, part, pure=False,
                                         key=f"ctrqp-chunk-{token}-{k}-{todo.tries.get(k, 0)}")
                running[fut.key] = (k, part, fut)
                pending.add(fut)

        submit_more()
        for fut in pending:
            k, part, _ = running.pop(fut.key)
            if fut.status != "finished":
                todo.retry(k, part, f"failed on the cluster ({fut.exception()!r})")
                submit_more()
                continue
            result = fut.result()
            fut.release()
            submit_more()
            yield k, result

    def stop(self) -> None:
        """Cancel the chunks still running."""
        futures = [fut for _, _, fut in self.running.values()]
        if futures:
            self.client.cancel(futures, force=True)
        self.running = {}

    def close(self) -> None:
        """Close the client and the cluster this engine started."""
        if self.owned:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()
                self.cluster = None

    def describe(self) -> str:
        kind = "LocalCluster" if self.cluster is not None else "cluster"
        return (f"Dask {kind} at {self.client.scheduler.address} ({self.workers} worker "
                f"threads), dashboard {self.dashboard}")
