"""Benchmarks of the elastic stability (issue 11): the cost of the measure and of its gradient
against the Hessian set, and a fuzz of cold solves, the solver without the fallbacks (stages
0-4 of :mod:`ctrqp.mechanics.shooting`, the solver before them) against the full one, side by
side in one run. Timings are single-threaded, best of 3 where
repeated; nothing here asserts a time.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np

from ctrqp.bench import sets
from ctrqp.bench.common import emit, run_cases, stats, timed
from ctrqp.derivatives import kinematics_at
from ctrqp.errors import ConvergenceError, UnstableEquilibriumWarning
from ctrqp.mechanics import core
from ctrqp.mechanics.shooting import TOLERANCE, solve_shape
from ctrqp.mechanics.stability import elastic_stability, stability_gradient
from ctrqp.robot import paper_robot
from ctrqp.robot import preset as preset_robot

__all__ = ["bench_stability", "fuzz_cold_solves"]


def _cost_case(args):
    q, w, preset = args
    robot = preset_robot(preset)
    shape = solve_shape(robot, q, w, check_stability=False)
    t_measure, test = timed(lambda: elastic_stability(shape))
    shape.jacobi_test  # noqa: B018 - cached: the gradient timing below is the gradient alone
    t_gradient, _ = timed(lambda: stability_gradient(shape))
    t_first, _ = timed(lambda: kinematics_at(shape))
    t_hessian, _ = timed(lambda: kinematics_at(shape, hessians=True))
    return t_measure, t_gradient, t_first, t_hessian, test.index


def bench_stability(samples: int = 100, seed: int = 0, json_path: str | None = None,
                    quiet: bool = False, workers: int = 1, preset: str = "paper") -> dict:
    """The stability measure (the conjugate-point count with its determinant), the measure
    with its q-gradient, the first-order set (J, C) and the Hessian set (J, C, dJ, dC) at the
    same solved shapes (the honest set of :mod:`ctrqp.bench.sets`: curved sections
    overlapping in at least 3/4, half loaded), each best of 3; medians and the medians of the
    per-configuration ratios to the Hessian set. ``preset`` names the robot
    (:data:`ctrqp.robot.PRESETS`)."""
    robot = preset_robot(preset)
    cases = [(c.q, c.wrench, preset) for c in sets.honest_cases(robot, samples, seed)]
    rows = np.array(run_cases(_cost_case, cases, workers, quiet, "bench stability"), dtype=float)
    measure, gradient, first, hessian = (rows[:, k] for k in range(4))
    result: dict[str, Any] = {
        "samples": samples, "seed": seed, "preset": preset,
        "unstable": int(np.count_nonzero(rows[:, 4])),
        "measure_ms": stats(measure * 1e3), "gradient_ms": stats(gradient * 1e3),
        "measure_and_gradient_ms": stats((measure + gradient) * 1e3),
        "first_order_set_ms": stats(first * 1e3), "hessian_set_ms": stats(hessian * 1e3),
        "ratio_measure_hessian": float(np.median(measure / hessian)),
        "ratio_gradient_hessian": float(np.median(gradient / hessian)),
        "ratio_measure_and_gradient_hessian": float(np.median((measure + gradient) / hessian)),
    }
    lines = [f"ctrqp bench stability: {samples} configurations of the {preset} robot (seed "
             f"{seed}, half loaded, "
             f"{result['unstable']} unstable), single thread, best of 3",
             f"{'':34}{'median':>10}{'p10':>10}{'p90':>10}{'max':>10}"]
    for key, label in [("measure_ms", "stability measure (ms)"),
                       ("gradient_ms", "q-gradient alone (ms)"),
                       ("measure_and_gradient_ms", "measure + q-gradient (ms)"),
                       ("first_order_set_ms", "first-order set J, C (ms)"),
                       ("hessian_set_ms", "Hessian set J, C, dJ, dC (ms)")]:
        s = result[key]
        lines.append(f"{label:34}" + "".join(f"{s[k]:>10.3g}" for k in ("median", "p10",
                                                                        "p90", "max")))
    lines.append(f"median ratio to the Hessian set: measure {result['ratio_measure_hessian']:.3f}"
                 f", gradient {result['ratio_gradient_hessian']:.3f}, both "
                 f"{result['ratio_measure_and_gradient_hessian']:.3f}")
    return emit(result, lines, json_path, quiet)


RANDOM_TORSION = 30.0
"""Half-range (1/m) of the random ``u_iz(0)`` starts of the fuzz's reference Newton."""

RANDOM_MOMENT = 0.1
"""Half-range (N m) of the random ``m_xy(0)`` starts of the fuzz's reference Newton."""


def _cold(robot, q, w, **options):
    """``(solved, seconds, shape or None)`` of one cold solve."""
    t = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnstableEquilibriumWarning)
            shape = solve_shape(robot, q, w, **options)
    except ConvergenceError:
        return False, time.perf_counter() - t, None
    return True, time.perf_counter() - t, shape


def random_start_equilibria(robot, q, w, starts: int, seed: int) -> int:
    """How many distinct equilibria plain Newton finds from ``starts`` random ``y_u(0)``
    (``u_iz`` within +-:data:`RANDOM_TORSION`, ``m_xy`` within +-:data:`RANDOM_MOMENT`)."""
    rng = np.random.default_rng(seed)
    scale = np.r_[np.ones(robot.n), np.full(2, 1.0 / robot.tube_table[:, 0].sum())]
    found: list[np.ndarray] = []
    for _ in range(starts):
        y0 = np.r_[rng.uniform(-RANDOM_TORSION, RANDOM_TORSION, robot.n),
                   rng.uniform(-RANDOM_MOMENT, RANDOM_MOMENT, 2)]
        try:
            res = core.newton(robot.tube_table, q, w, y0, robot.max_step, TOLERANCE, 30, 20)
        except np.linalg.LinAlgError:
            continue
        if res[6] and all(np.abs(scale * (res[0] - y)).max() > 1e-6 for y in found):
            found.append(res[0])
    return len(found)


def _fuzz_case(args):
    k, q, w, starts, seed = args
    robot = paper_robot()
    before = _cold(robot, q, w, fallbacks=False, check_stability=False)
    after = _cold(robot, q, w)  # includes the stability test (the warning)
    shape = after[2]
    reference = (random_start_equilibria(robot, q, w, starts, seed + k)
                 if not (before[0] and after[0]) else -1)
    return (before[0], before[1], after[0], after[1], reference,
            None if shape is None else shape.method, None if shape is None else shape.stable)


def fuzz_cold_solves(samples: int = 2400, seed: int = 0, starts: int = 300,
                     json_path: str | None = None, quiet: bool = False,
                     workers: int = 1) -> dict:
    """Cold solves of ``samples`` random loaded configurations (joints within the paper's
    limits, tip force components within +-0.25 N, moments within +-5e-3 N m): the solver
    without the fallbacks of stages 5-8 ("before") and the full one ("after", with its
    stability test), failures and times side by side. Every configuration that fails either
    is searched by plain Newton from ``starts`` random starts: a failure "with an equilibrium"
    is one where that search converges."""
    robot = paper_robot()
    rng = np.random.default_rng(seed)
    cases = []
    for k in range(samples):
        q = robot.random_q(rng)
        w = np.r_[rng.uniform(-0.25, 0.25, 3), rng.uniform(-5e-3, 5e-3, 3)]
        cases.append((k, q, w, starts, seed))
    rows = run_cases(_fuzz_case, cases, workers, quiet, "fuzz cold solves")
    ok_b, t_b, ok_a, t_a, ref = (np.array([r[i] for r in rows], dtype=float) for i in range(5))
    ok_b, ok_a = ok_b.astype(bool), ok_a.astype(bool)

    def failures(ok):
        bad = np.flatnonzero(~ok)
        return {"count": int(bad.size), "with_equilibrium": int(np.count_nonzero(ref[bad] > 0)),
                "configurations": [{"q": cases[i][1].tolist(), "wrench": cases[i][2].tolist(),
                                    "random_start_equilibria": int(ref[i])} for i in bad]}

    methods = [r[5] for r in rows if r[5] is not None]
    fallbacks = {m: methods.count(m) for m in ("snap-through", "multistart",
                                                   "stable-search")}
    result: dict[str, Any] = {
        "samples": samples, "seed": seed, "random_starts": starts,
        "before": {"failures": failures(ok_b), "cold_ms": stats(t_b * 1e3),
                   "p99_ms": float(np.percentile(t_b, 99) * 1e3)},
        "after": {"failures": failures(ok_a), "cold_ms": stats(t_a * 1e3),
                  "p99_ms": float(np.percentile(t_a, 99) * 1e3),
                  "fallbacks": fallbacks,
                  "unstable": sum(1 for r in rows if r[6] is False)},
    }
    lines = [f"ctrqp fuzz of cold solves: {samples} loaded configurations (seed {seed}), "
             f"single thread; random-start Newton reference: {starts} starts"]
    for key, label in (("before", "without fallbacks (stages 0-4)"),
                       ("after", "full solver (stages 0-8, stability test)")):
        r = result[key]
        f = r["failures"]
        lines.append(f"{label:42} failures {f['count']:>4} ({f['with_equilibrium']} with an "
                     f"equilibrium)  cold median {r['cold_ms']['median']:.3g} ms, p99 "
                     f"{r['p99_ms']:.3g} ms, max {r['cold_ms']['max']:.3g} ms")
    lines.append(f"full solver: {fallbacks['snap-through']} solved by snap-through, "
                 f"{fallbacks['multistart']} by the multi-start, {fallbacks['stable-search']} "
                 f"stable equilibria found in place of an unstable one, "
                 f"{result['after']['unstable']} unstable equilibria left")
    return emit(result, lines, json_path, quiet)
