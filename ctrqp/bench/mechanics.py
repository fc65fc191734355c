"""Benchmarks (``ctrqp bench fk | hessian``): timings side by side with a baseline in one run.

Every timing is single-threaded (one process per worker, numba without threads) and taken with
``time.perf_counter`` around the library call only; accuracy is computed outside the timed
region. Results are printed as a table and optionally written as JSON.
"""

from __future__ import annotations

import json
import multiprocessing
import time
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from ctrqp import finite_difference as fd
from ctrqp.derivatives import kinematics_at
from ctrqp.errors import ConfigurationError, ConvergenceError
from ctrqp.mechanics import core
from ctrqp.mechanics.adaptive import evaluate_adaptive
from ctrqp.robot import DEFAULT_MAX_STEP, paper_robot

NEIGHBOUR = np.array([2e-3, 2e-4, 2e-3, 2e-4, 2e-3, 2e-4])
"""Joint offset of the warm-start neighbour (rad, m per joint pair): one control step's worth."""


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


def sample_configurations(samples: int, seed: int, *, loaded: bool):
    """Fixed random set: valid joints (gamma in the paper's limits), and for ``loaded`` every
    other one with a tip wrench up to 0.25 N / 5e-3 N m; only configurations that solve."""
    robot = paper_robot()
    rng = np.random.default_rng(seed)
    out: list[tuple[np.ndarray, np.ndarray]] = []
    while len(out) < samples:
        q = robot.random_q(rng)
        w = np.zeros(6)
        if loaded and len(out) % 2 == 1:
            w = np.r_[rng.uniform(-0.25, 0.25, 3), rng.uniform(-5e-3, 5e-3, 3)]
        try:
            robot.solve(q, w)
            robot.solve(q + NEIGHBOUR, w)
        except Exception:  # out of limits or no equilibrium found: not part of the set
            continue
        out.append((q, w))
    return out


def reference_tip(robot, q, w, yu) -> np.ndarray:
    """Tip position by shooting with SciPy DOP853 (rtol 1e-11) from ``yu`` (Newton on the
    adaptive first-order jets)."""
    S1 = core.unknown_seeds(robot.n)
    for _ in range(10):
        Y, b, _ = evaluate_adaptive(robot, q, w, yu, S1, method="DOP853", rtol=1e-11,
                                    atol=1e-13)
        if np.abs(b[:, 0]).max() < 1e-12:
            break
        yu = yu - np.linalg.solve(b[:, 1:], b[:, 0])
    return Y[9:12, 0].copy()


def _fk_case(args):
    q, w = args
    robot = paper_robot()
    cold_t, cold = timed(lambda: robot.solve(q, w))
    neighbour = robot.solve(q + NEIGHBOUR, w)
    warm_t, warm = timed(lambda: robot.solve(q, w, guess=neighbour))
    err = float(np.linalg.norm(warm.tip_position - reference_tip(robot, q, w, warm.y_u0)))
    return cold_t, warm_t, cold.rhs_evaluations, warm.rhs_evaluations, warm.iterations, err


def run_cases(fn, cases, workers: int, quiet: bool, desc: str):
    if workers <= 1:
        return [fn(c) for c in tqdm(cases, desc=desc, disable=quiet)]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(workers) as pool:
        return list(tqdm(pool.imap(fn, cases, chunksize=max(1, len(cases) // (20 * workers))),
                         total=len(cases), desc=desc, disable=quiet))


def emit(result: dict, lines: list[str], json_path: str | None, quiet: bool) -> dict:
    if not quiet:
        print("\n".join(lines))
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(result, fh, indent=2)
    return result


def fk(samples: int = 100, seed: int = 0, json_path: str | None = None, quiet: bool = False,
       workers: int = 1) -> dict:
    """Cold and warm-started shape solves over a fixed random set (half loaded), with the tip
    error against a SciPy DOP853 shooting reference."""
    cases = sample_configurations(samples, seed, loaded=True)
    rows = run_cases(_fk_case, cases, workers, quiet, "bench fk")
    cold, warm, ev_cold, ev_warm, iters, err = (np.array(c) for c in zip(*rows, strict=True))
    result = {
        "samples": samples, "seed": seed, "max_step": DEFAULT_MAX_STEP,
        "cold_ms": stats(cold * 1e3), "warm_ms": stats(warm * 1e3),
        "rhs_evaluations_cold": stats(ev_cold), "rhs_evaluations_warm": stats(ev_warm),
        "warm_iterations": stats(iters), "tip_error_m": stats(err),
    }
    lines = [f"ctrqp bench fk: {samples} configurations (seed {seed}, half loaded), "
             f"max_step {DEFAULT_MAX_STEP * 1e3:g} mm, single thread",
             f"{'':24}{'median':>10}{'p10':>10}{'p90':>10}{'max':>10}"]
    for key, label in [("cold_ms", "cold solve (ms)"), ("warm_ms", "warm solve (ms)"),
                       ("rhs_evaluations_cold", "RHS evals, cold"),
                       ("rhs_evaluations_warm", "RHS evals, warm"),
                       ("warm_iterations", "Newton iters, warm"),
                       ("tip_error_m", "tip error vs DOP853 (m)")]:
        s: dict = result[key]  # type: ignore[assignment]
        lines.append(f"{label:24}" + "".join(f"{s[k]:>10.3g}" for k in ("median", "p10", "p90",
                                                                        "max")))
    return emit(result, lines, json_path, quiet)


HESSIAN_COLUMNS = (
    ("DP rk4 6mm", "dp", "rk4", 0.006),
    ("DP rk4 3mm", "dp", "rk4", 0.003),
    ("DP rk4 1.5mm", "dp", "rk4", 0.0015),
    ("FD rk4 6mm", "fd", "rk4", 0.006),
    ("FD rk4 3mm", "fd", "rk4", 0.003),
    ("FD rk4 1.5mm", "fd", "rk4", 0.0015),
    ("FD RK45", "fd", "RK45", 1e-6),
    ("FD RK23", "fd", "RK23", 1e-6),
    ("FD DOP853", "fd", "DOP853", 1e-6),
)
"""Table 3 columns: (label, method, integrator, max_step or rtol)."""


def _hessian_case(args):
    q, columns = args
    robot = paper_robot()
    try:
        base = robot.solve(q)
        # the Hessian set of one control step: FK warm-started from the previous step's
        # shape one joint step away, then J, C, dJ, dC
        t = time.perf_counter()
        shape = robot.solve(q + NEIGHBOUR, guess=base)
        t_fk = time.perf_counter() - t
    except (ConfigurationError, ConvergenceError):
        return None
    kin = kinematics_at(shape, hessians=True)
    t_set = time.perf_counter() - t
    out = {"set": (t_fk, t_set, kin.rhs_evaluations + shape.rhs_evaluations)}
    if not columns:
        return out
    fine = kinematics_at(paper_robot(max_step=2.5e-4).solve(q, guess=base), hessians=True)
    for label, method, integrator, setting in columns:
        col_robot = paper_robot(max_step=setting if integrator == "rk4" else DEFAULT_MAX_STEP)
        col_shape = col_robot.solve(q, guess=base)
        if method == "dp":
            t, res = timed(lambda s=col_shape: kinematics_at(s, hessians=True))
            dJ, dC, evals = res.dJ, res.dC, res.rhs_evaluations
        else:
            t, res = timed(lambda s=col_shape, i=integrator, r=setting: fd.paper_hessians(
                s, h=1e-6 if i == "rk4" else 1e-5, integrator=i, rtol=r),
                repeat=3 if integrator == "rk4" else 1)
            _, _, dJ, dC, evals = res
        err = max(np.abs(dJ - fine.dJ).max() / np.abs(fine.dJ).max(),
                  np.abs(dC - fine.dC).max() / np.abs(fine.dC).max())
        out[label] = (t, evals, err)
    return out


def _table3(result: dict, rows: list) -> list[str]:
    """Fill ``result["columns"]`` and the DP / FD ratios from the subset's rows; the table."""
    for label, method, integrator, setting in HESSIAN_COLUMNS:
        vals = [r[label] for r in rows if label in r]
        t, ev, err = (np.array(v, dtype=float) for v in zip(*vals, strict=True))
        result["columns"][label] = {
            "method": method, "integrator": integrator, "setting": setting,
            "configurations": len(vals), "time_ms": stats(t * 1e3),
            "rhs_evaluations": stats(ev), "max_rel_error": float(err.max())}
    for step in ("6mm", "3mm", "1.5mm"):
        dp = result["columns"][f"DP rk4 {step}"]["time_ms"]["median"]
        fdm = result["columns"][f"FD rk4 {step}"]["time_ms"]["median"]
        result[f"ratio_dp_fd_{step}"] = dp / fdm
    cols = result["columns"]
    width = 14
    return [f"Table 3 (derivatives at a solved shape) on {result['subset']} configurations:",
            f"{'':28}" + "".join(f"{c[0]:>{width}}" for c in HESSIAN_COLUMNS),
            f"{'median time (ms)':28}" + "".join(
                f"{cols[c[0]]['time_ms']['median']:>{width}.3g}" for c in HESSIAN_COLUMNS),
            f"{'RHS evaluations (median)':28}" + "".join(
                f"{cols[c[0]]['rhs_evaluations']['median']:>{width}.0f}"
                for c in HESSIAN_COLUMNS),
            f"{'max rel. Hessian error':28}" + "".join(
                f"{cols[c[0]]['max_rel_error']:>{width}.2e}" for c in HESSIAN_COLUMNS),
            "DP / FD time ratio (same RK4 grid): " + ", ".join(
                f"{s}: {result[f'ratio_dp_fd_{s}']:.3f}" for s in ("6mm", "3mm", "1.5mm"))]


def hessian(samples: int = 1000, seed: int = 0, json_path: str | None = None,
            quiet: bool = False, workers: int = 2, subset: int = 50) -> dict:
    """The paper's Table 3: Hessian set (J, C, dJ, dC) by derivative propagation (DP) and by
    the paper's finite-difference baseline (FD), per integrator setting, side by side.

    Every one of the ``samples`` random valid configurations (unloaded, as in the paper) times
    the full Hessian set of a control step at the default grid -- FK warm-started from a
    neighbouring configuration plus J, C, dJ, dC. The first ``subset`` of them also run every
    column (derivatives at a solved shape, best of 3, SciPy columns once) and the error against
    a tight reference (DP with RK4 at 0.25 mm, computed outside the timed region); ``subset=0``
    skips that table. The wall time is for ``workers`` processes.
    """
    if samples < 1 or subset < 0 or workers < 1:
        raise ValueError(f"need samples >= 1, subset >= 0, workers >= 1; got {samples}, "
                         f"{subset}, {workers}")
    robot = paper_robot()
    rng = np.random.default_rng(seed)
    qs = [robot.random_q(rng) for _ in range(samples)]
    jobs = [(q, HESSIAN_COLUMNS if k < subset else ()) for k, q in enumerate(qs)]
    t0 = time.perf_counter()
    rows = [r for r in run_cases(_hessian_case, jobs, workers, quiet, "bench hessian") if r]
    wall = time.perf_counter() - t0
    t_fk, t_set, ev_set = (np.array(v, dtype=float) for v in zip(*[r["set"] for r in rows],
                                                                 strict=True))
    result = {"samples": samples, "solved": len(rows), "seed": seed,
              "subset": min(subset, len(rows)), "workers": workers, "wall_s": wall,
              "hessian_set_ms": stats(t_set * 1e3), "fk_warm_ms": stats(t_fk * 1e3),
              "hessian_set_rhs_evaluations": stats(ev_set), "columns": {}}
    hs = stats(t_set * 1e3)
    lines = [f"ctrqp bench hessian: {len(rows)} random configurations (seed {seed}), "
             f"{workers} worker(s), wall {wall:.1f} s",
             f"Hessian set per control step (FK warm + J + C + dJ + dC, default grid, single "
             f"thread): median {hs['median']:.3g} ms, p10 {hs['p10']:.3g}, p90 {hs['p90']:.3g}"
             f" (FK part median {stats(t_fk * 1e3)['median']:.3g} ms)"]
    if result["subset"]:
        lines += _table3(result, rows)
    return emit(result, lines, json_path, quiet)


__all__ = ["emit", "fk", "hessian", "reference_tip", "run_cases", "sample_configurations",
           "stats", "timed"]
