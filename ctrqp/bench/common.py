"""What the benchmarks share: the packages timed side by side (this ctrqp and an optional
baseline copy of an earlier release), warm-up, the process pool, best-of timing, statistics
and the printed / JSON output."""

from __future__ import annotations

import importlib
import json
import multiprocessing
import time
import warnings
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from ctrqp.errors import ConfigurationError, CtrqpWarning

__all__ = ["codes", "emit", "module", "robot_of", "run_cases", "stats", "timed", "warm_up"]


def stats(values) -> dict:
    """Median, 10th and 90th percentiles and maximum of ``values``."""
    a = np.asarray(values, dtype=float)
    return {"median": float(np.median(a)), "p10": float(np.percentile(a, 10)),
            "p90": float(np.percentile(a, 90)), "max": float(a.max())}


def timed(fn: Callable, repeat: int = 3):
    """Best of ``repeat`` calls (the first warms caches) and the last result."""
    best = np.inf
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def codes(baseline: str | None) -> list:
    """The packages to time: this ctrqp, then the module ``baseline`` if given.

    A baseline is a copy of an earlier release under another name, e.g. for the commit
    ``7a76393``::

        git archive 7a76393 ctrqp | tar -x -C /tmp/base && mv /tmp/base/ctrqp /tmp/base/ctrqp_base
        sed -i -E 's/\\bctrqp\\./ctrqp_base./g; s/^(from|import) ctrqp\\b/\\1 ctrqp_base/' \\
            $(grep -rl ctrqp /tmp/base/ctrqp_base --include=*.py)
        PYTHONPATH=/tmp/base ctrqp-bench ... baseline="ctrqp_base"

    Raises :class:`~ctrqp.errors.ConfigurationError` where ``baseline`` cannot be imported.
    """
    out = [importlib.import_module("ctrqp")]  # the package as a whole, like the baseline
    if baseline:
        try:
            out.append(importlib.import_module(baseline))
        except ImportError as exc:
            raise ConfigurationError(
                f"the baseline {baseline!r} cannot be imported ({exc}): make a renamed copy "
                "of an earlier ctrqp (see ctrqp.bench.common.codes) and put its parent folder "
                "on PYTHONPATH") from None
    return out


def module(pkg, name: str):
    """Submodule ``name`` of package ``pkg`` (this ctrqp or a baseline copy)."""
    return importlib.import_module(f"{pkg.__name__}.{name}")


def robot_of(pkg, preset: str = "paper", max_step: float | None = None):
    """The preset robot ``preset`` (:data:`ctrqp.robot.PRESETS`) of package ``pkg`` at
    ``max_step``; by default at the step bound its core recommends (``core.STEP_BOUND``; a
    release without one: its default). :class:`~ctrqp.errors.ConfigurationError` if ``pkg``
    has no such preset (a baseline release may have only the paper robot)."""
    step = max_step
    if step is None:
        step = getattr(module(pkg, "mechanics.core"), "STEP_BOUND", None)
    presets = getattr(module(pkg, "robot"), "PRESETS", {"paper": pkg.paper_robot})
    if preset not in presets:
        raise ConfigurationError(f"{pkg.__name__} has no robot preset {preset!r} (it has "
                                 f"{', '.join(presets)})")
    return presets[preset]() if step is None else presets[preset](step)


def warm_up(baseline: str | None = None) -> None:
    """Compile / load every kernel the benchmarks time (a cold and a warm loaded solve, the
    Hessian set) in this process, for this ctrqp and the baseline."""
    for pkg in codes(baseline):
        robot = robot_of(pkg)
        q = robot.q_from([0.3, 2.0, -1.0], [0.0251, 0.0203, 0.0752])
        w = [0.05, -0.1, -0.2, 0.0, 0.0, 0.0]
        shape = robot.solve(q, w)
        shape = robot.solve(q + 1e-3, w, guess=shape)
        module(pkg, "derivatives").kinematics_at(shape, hessians=True, points=[0.05])


def _worker(baseline: str | None) -> None:
    """A benchmark worker: ctrqp's warnings off (the honest sets hold unstable equilibria on
    purpose; a benchmark reports times and counts, not each case), kernels warmed up."""
    warnings.simplefilter("ignore", CtrqpWarning)
    warm_up(baseline)


def run_cases(fn, cases, workers: int, quiet: bool, desc: str, baseline: str | None = None):
    """``fn`` over ``cases`` in order, on ``workers`` processes (each a :func:`_worker`).
    The baseline is imported here first: a worker whose initializer fails would be replaced
    forever (a hang, not an error)."""
    codes(baseline)
    if workers <= 1:
        with warnings.catch_warnings():
            _worker(baseline)
            return [fn(c) for c in tqdm(cases, desc=desc, disable=quiet)]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(workers, initializer=_worker, initargs=(baseline,)) as pool:
        return list(tqdm(pool.imap(fn, cases, chunksize=max(1, len(cases) // (20 * workers))),
                         total=len(cases), desc=desc, disable=quiet))


def emit(result: dict, lines: list[str], json_path: str | None, quiet: bool) -> dict:
    """Print ``lines`` (unless ``quiet``), write ``result`` to ``json_path``; returns it."""
    if not quiet:
        print("\n".join(lines))
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(result, fh, indent=2)
    return result
