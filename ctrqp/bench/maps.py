"""``ctrqp bench map``: throughput of batch maps (issue 13) on this machine.

Every case times the whole :func:`ctrqp.batch.evaluate` call on seeded random samples of the
paper robot's joint space, unloaded (:class:`ctrqp.batch.Samples`), and reports
configurations per second; "warm" cases time the same call on an engine that is already
started (worker processes up, kernels loaded; the median of :data:`REPEATS` calls), "call"
cases include the start:

* ``tip``: tip only, every core; ``jvmi``: tip, J and VMI; ``hessian``: the Hessian set
  (J, C, dJ, dC: the paper's Table 3 quantities);
* ``scaling``: tip only on 1 and on every local worker (warm), the speed-up;
* ``dask``: tip only on a Dask ``LocalCluster`` of one process per core against the local
  engine (both warm, and the cluster's start);
  both cases start their two engines first and let them take turns, :data:`REPEATS` rounds,
  medians (one run after the other, the machine's drift made the speed-up anything from
  x1.7 to x2.2);
* ``memory``: the peak resident memory of a fresh process that streams a tip-only map of
  N rows to ``.npz`` (its own, and the largest of its workers'), for each N;
* ``warm``: the time per row of one process for a warm-start map (``start="warm"``, tip
  and stability) of a grid (:data:`WARM_GRID`), against ``baseline`` as ``rows`` does;
* ``rows``: the time per row of one process (``engine="serial"``, no worker start) for each
  of tip, jvmi and hessian; with ``baseline`` (an importable copy of an earlier ctrqp, see
  :func:`ctrqp.bench.common.codes`) both codes alternate on the same rows, :data:`REPEATS`
  rounds, medians and the ratio (steadier than the engine cases on a shared machine).

Benchmarks are not tests: nothing here asserts a time.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import ctrqp.batch as cb
from ctrqp.batch.dask_engine import DaskEngine
from ctrqp.batch.engines import LocalEngine
from ctrqp.bench.common import codes, module
from ctrqp.errors import ConfigurationError
from ctrqp.robot import paper_robot

__all__ = ["CASES", "bench_map", "table"]

CASES = ("tip", "jvmi", "hessian", "scaling", "dask", "warm", "rows", "memory")
"""The cases, in the order they run (``warm``, ``rows`` and ``memory`` only when asked for)."""

REPEATS = 3
"""Calls of a warm case; the median is reported (one call varied by up to 2x on the shared
machine)."""

QUANTITIES = {"tip": ("tip",), "jvmi": ("tip", "J", "vmi"), "hessian": ("J", "C", "dJ", "dC")}


def _timed(rows, quantities, engine) -> float:
    robot = paper_robot()
    t0 = time.perf_counter()
    cb.evaluate(robot, rows, quantities=quantities, engine=engine, progress=False)
    return time.perf_counter() - t0


def _warm(engine, quantities) -> None:
    """Start ``engine`` and load its kernels on a few rows."""
    robot = paper_robot()
    cb.evaluate(robot, cb.Samples(robot, 4 * cb.SEGMENT * engine.workers, 99),
                quantities=quantities, engine=engine, progress=False)


def _case(name: str, count: int, seed: int, workers: int | None) -> dict:
    robot = paper_robot()
    rows = cb.Samples(robot, count, seed)
    engine = LocalEngine(workers)
    t_call = _timed(rows, QUANTITIES[name], engine)  # includes the start of the workers
    t_warm = statistics.median(_timed(rows, QUANTITIES[name], engine) for _ in range(REPEATS))
    engine.close()
    return {"rows": count, "workers": engine.workers, "call_s": t_call, "warm_s": t_warm,
            "call_per_s": count / t_call, "warm_per_s": count / t_warm}


def _alternating(rows, engines: Sequence) -> list[float]:
    """The median time of a tip-only map of ``rows`` on each of the started ``engines``, the
    engines taking turns for :data:`REPEATS` rounds (the machine's drift hits them alike)."""
    for engine in engines:
        _warm(engine, ("tip",))
    times: list[list[float]] = [[] for _ in engines]
    for _ in range(REPEATS):
        for k, engine in enumerate(engines):
            times[k].append(_timed(rows, ("tip",), engine))
    return [statistics.median(t) for t in times]


def _scaling(count: int, seed: int, workers: int | None) -> dict:
    rows = cb.Samples(paper_robot(), count, seed)
    sizes = (1, workers or os.cpu_count() or 1)
    engines = [LocalEngine(w) for w in sizes]
    try:
        one, many = _alternating(rows, engines)
    finally:
        for engine in engines:
            engine.close()
    return {"rows": count, "seconds": {str(sizes[0]): one, str(sizes[1]): many},
            "speedup": one / many, "workers": sizes[1]}


def _dask(count: int, seed: int, workers: int | None) -> dict:
    rows = cb.Samples(paper_robot(), count, seed)
    local = LocalEngine(workers)
    t0 = time.perf_counter()
    dask = DaskEngine(workers=workers)
    t_start = time.perf_counter() - t0
    try:
        t_local, t_dask = _alternating(rows, [local, dask])
        dashboard = dask.dashboard
    finally:
        local.close()
        dask.close()
    return {"rows": count, "local_s": t_local, "dask_s": t_dask, "cluster_start_s": t_start,
            "ratio": t_dask / t_local, "dashboard": dashboard}


def _per_row(pkgs, quantities, rows_of, start: str = "cold") -> tuple[list[float], int]:
    """Milliseconds per row of each code in ``pkgs`` for a map of ``quantities`` on the rows
    ``rows_of(batch, robot)``, one process: the codes alternate, :data:`REPEATS` rounds,
    medians (after a small map that compiles or loads the kernels); and the number of rows."""
    batches = [module(pkg, "batch") for pkg in pkgs]
    robots = [pkg.paper_robot() for pkg in pkgs]
    times: list[list[float]] = [[] for _ in pkgs]
    for batch, robot in zip(batches, robots, strict=True):
        batch.evaluate(robot, batch.Samples(robot, 64, 99), quantities=quantities,
                       engine="serial", progress=False, start=start)
    size = 0
    for _ in range(REPEATS):
        for k, (batch, robot) in enumerate(zip(batches, robots, strict=True)):
            rows = rows_of(batch, robot)
            size = rows.size
            t0 = time.perf_counter()
            batch.evaluate(robot, rows, quantities=quantities, engine="serial",
                           progress=False, start=start)
            times[k].append(time.perf_counter() - t0)
    return [1e3 * statistics.median(t) / size for t in times], size


def _rows(count: int, hessian_count: int, seed: int, baseline: str | None) -> dict:
    pkgs = codes(baseline)
    out: dict = {"codes": [pkg.__name__ for pkg in pkgs]}
    for name, quantities in QUANTITIES.items():
        n = hessian_count if name == "hessian" else count
        ms, _ = _per_row(pkgs, quantities,
                         lambda batch, robot, n=n: batch.Samples(robot, n, seed))
        out[name] = {"rows": n, "ms_per_row": dict(zip(out["codes"], ms, strict=True)),
                     "speedup": ms[-1] / ms[0]}
    return out


WARM_GRID = ((-3.0, 3.0, 40), (0.03, 0.07, 5), (2.0, 2.0, 1), (0.03, 0.06, 4),
             (-1.0, 1.0, 3), (0.05, 0.05, 1))
"""The ``warm`` case's grid of the paper robot, ``(first, last, count)`` per joint
``alpha_1, gamma_1, ..., gamma_3`` (rad, m): 2,400 rows on lines of 40 along ``alpha_1``."""


def _warm_rows(baseline: str | None) -> dict:
    """A warm-start map (``start="warm"``, tip and stability) of :data:`WARM_GRID`."""
    pkgs = codes(baseline)
    names = [pkg.__name__ for pkg in pkgs]

    def grid(batch, robot):
        return batch.Grid(robot, tuple(np.linspace(*axis) for axis in WARM_GRID))

    ms, size = _per_row(pkgs, ("tip", "stability"), grid, start="warm")
    return {"codes": names, "rows": size,
            "ms_per_row": dict(zip(names, ms, strict=True)), "speedup": ms[-1] / ms[0]}


def _memory(counts: Sequence[int], seed: int) -> dict:
    out = {}
    for n in counts:
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, "-m", "ctrqp.bench.maps", str(n), str(seed),
                   str(Path(tmp) / "map.npz")]
            done = subprocess.run(cmd, capture_output=True, text=True, check=True)
            out[str(n)] = json.loads(done.stdout.strip().splitlines()[-1])
    return out


def bench_map(*, samples: int = 4000, seed: int = 0, workers: int | None = None,
              hessian_samples: int = 2000, memory: Sequence[int] = (20_000, 100_000),
              parts: Sequence[str] | None = None, quiet: bool = True,
              json_path: str | None = None, baseline: str | None = None) -> dict:
    """Run the cases ``parts`` (default: all but ``warm``, ``rows`` and ``memory``); returns
    their figures (``baseline``: see the ``warm`` and ``rows`` cases); an unknown case raises
    :class:`~ctrqp.errors.ConfigurationError`."""
    parts = tuple(parts or CASES[:-3])
    unknown = sorted(set(parts) - set(CASES))
    if unknown:
        raise ConfigurationError(f"unknown cases {unknown} (available: {', '.join(CASES)})")
    codes(baseline)  # an unimportable baseline fails before any case runs
    data: dict = {"samples": samples, "seed": seed, "cpus": os.cpu_count()}
    for part in parts:
        if not quiet:
            print(f"bench map: {part} ...", file=sys.stderr)
        if part in ("tip", "jvmi"):
            data[part] = _case(part, samples, seed, workers)
        elif part == "hessian":
            data[part] = _case(part, hessian_samples, seed, workers)
        elif part == "scaling":
            data[part] = _scaling(samples, seed, workers)
        elif part == "dask":
            data[part] = _dask(samples, seed, workers)
        elif part == "warm":
            data[part] = _warm_rows(baseline)
        elif part == "rows":
            data[part] = _rows(samples, hessian_samples, seed, baseline)
        else:
            data[part] = _memory(memory, seed)
    return data


def table(data: dict) -> str:
    """The figures as lines of text."""
    lines = [f"batch maps, paper robot, unloaded, random samples (seed {data['seed']}), "
             f"{data['cpus']} cpus:"]
    for name in ("tip", "jvmi", "hessian"):
        if name in data:
            d = data[name]
            lines.append(f"  {name:8s} {d['rows']:>8d} rows, {d['workers']} workers: "
                         f"{d['call_per_s']:9.0f}/s whole call ({d['call_s']:.2f} s), "
                         f"{d['warm_per_s']:9.0f}/s warm ({d['warm_s']:.2f} s)")
    if "scaling" in data:
        d = data["scaling"]
        secs = ", ".join(f"{k} worker(s) {v:.2f} s" for k, v in d["seconds"].items())
        lines.append(f"  scaling  tip only, {d['rows']} rows: {secs}: x{d['speedup']:.2f}")
    if "dask" in data:
        d = data["dask"]
        lines.append(f"  dask     tip only, {d['rows']} rows: local {d['local_s']:.2f} s, "
                     f"LocalCluster {d['dask_s']:.2f} s (x{d['ratio']:.2f}; cluster start "
                     f"{d['cluster_start_s']:.1f} s), dashboard {d['dashboard']}")
    if "warm" in data:
        d = data["warm"]
        ms = ", ".join(f"{k} {v:.3f}" for k, v in d["ms_per_row"].items())
        ratio = f" (this code x{d['speedup']:.2f} faster)" if len(d["codes"]) > 1 else ""
        lines.append(f"  warm     tip and stability, warm starts along grid lines, {d['rows']} "
                     f"rows, one process: ms per row {ms}{ratio}")
    if "rows" in data:
        d = data["rows"]
        for name in QUANTITIES:
            ms = ", ".join(f"{k} {v:.3f}" for k, v in d[name]["ms_per_row"].items())
            ratio = (f" (this code x{d[name]['speedup']:.2f} faster)" if len(d["codes"]) > 1
                     else "")
            lines.append(f"  rows     {name}, {d[name]['rows']} rows, one process: ms per row "
                         f"{ms}{ratio}")
    for n, d in data.get("memory", {}).items():
        lines.append(f"  memory   tip only, {int(n):>8d} rows streamed to .npz: peak RSS "
                     f"{d['parent_mb']:.0f} MB (process), {d['worker_mb']:.0f} MB (largest "
                     f"worker), {d['seconds']:.1f} s")
    return "\n".join(lines)


def _memory_child(n: int, seed: int, path: str) -> None:
    """The memory case's process: stream ``n`` tip-only rows to ``path``; print figures."""
    robot = paper_robot()
    t0 = time.perf_counter()
    cb.stream(robot, cb.Samples(robot, n, seed), path, quantities=("tip",), progress=False)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    workers = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(json.dumps({"parent_mb": peak, "worker_mb": workers,
                      "seconds": time.perf_counter() - t0}))


if __name__ == "__main__":
    _memory_child(int(sys.argv[1]), int(sys.argv[2]), sys.argv[3])
