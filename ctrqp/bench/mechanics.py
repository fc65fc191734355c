"""Benchmarks (``ctrqp bench fk | hessian``) and the accuracy study, side by side in one run.

Every timing is single-threaded (one process per worker, numba without threads) and taken with
``time.perf_counter`` around the library call only; accuracy is computed outside the timed
region. The configurations are the honest sets of :mod:`ctrqp.bench.sets` (``legacy=True``:
the first release's). ``baseline`` names an importable copy of an earlier ctrqp (e.g. a
package ``ctrqp_base`` made from a release, see :func:`codes`) timed on the same
configurations, interleaved per configuration so that machine noise hits both alike; the
tables give both medians and their ratio. Results are printed and optionally written as JSON.
"""

from __future__ import annotations

import time

import numpy as np

from ctrqp import finite_difference as fd
from ctrqp.bench import sets
from ctrqp.bench.accuracy import (
    REFERENCE_RTOL,
    reference_kinematics,
    reference_solution,
    relative_error,
)
from ctrqp.bench.common import codes, emit, module, robot_of, run_cases, stats, timed
from ctrqp.derivatives import kinematics_at
from ctrqp.mechanics import core
from ctrqp.robot import preset as preset_robot


def _grids(steps: dict) -> str:
    return ", ".join(f"{name}: max_step {step * 1e3:g} mm" for name, step in steps.items())


def _side_by_side(result: dict, keys: list[tuple[str, str]], names: list[str]) -> list[str]:
    """Median / p10 / p90 per code and, with a baseline, the ratio of the medians."""
    hdr = f"{'':28}" + "".join(f"{n + ' median':>18}{'p10':>9}{'p90':>9}" for n in names)
    if len(names) > 1:
        hdr += f"{'ratio':>9}"
    lines = [hdr]
    for key, label in keys:
        row = f"{label:28}"
        for name in names:
            s = result[name][key]
            row += f"{s['median']:>18.4g}{s['p10']:>9.3g}{s['p90']:>9.3g}"
        if len(names) > 1:
            ratio = result[names[1]][key]["median"] / result[names[0]][key]["median"]
            result.setdefault("ratio_baseline_over_new", {})[key] = ratio
            row += f"{ratio:>9.2f}"
        lines.append(row)
    return lines


def _fk_code(pkg, case, preset: str):
    """Timings of one configuration with package ``pkg``'s robot ``preset``: cold solve, warm
    solve, warm solve with J and C; RHS evaluations, iterations, the warm tip and its
    ``y_u(0)``."""
    robot = robot_of(pkg, preset)
    kin_at = module(pkg, "derivatives").kinematics_at
    q, w = case.q, case.wrench
    previous = robot.solve(case.previous, w)
    cold_t, cold = timed(lambda: robot.solve(q, w))
    warm_t, warm = timed(lambda: robot.solve(q, w, guess=previous))
    jc_t, _ = timed(lambda: kin_at(robot.solve(q, w, guess=previous)))
    return (cold_t, warm_t, jc_t, cold.rhs_evaluations, warm.rhs_evaluations, warm.iterations,
            warm.tip_position, warm.y_u0)


def _fk_case(args):
    case, baseline, preset = args
    out = [_fk_code(pkg, case, preset) for pkg in codes(baseline)]
    _, ref_tip = reference_solution(preset_robot(preset), case.q, case.wrench, out[0][7])
    return [(*r[:6], float(np.linalg.norm(r[6] - ref_tip))) for r in out]


FK_KEYS = [("cold_ms", "cold solve (ms)"), ("warm_ms", "warm solve (ms)"),
           ("fk_j_c_ms", "warm solve + J + C (ms)"),
           ("rhs_evaluations_cold", "RHS evals, cold"),
           ("rhs_evaluations_warm", "RHS evals, warm"),
           ("warm_iterations", "iterations, warm"),
           ("tip_error_m", "tip error vs DOP853 (m)")]

FK_HALVES = [("warm_unloaded_ms", "warm solve, unloaded (ms)"),
             ("warm_loaded_ms", "warm solve, loaded (ms)")]
"""The warm solve's times over the unloaded and the loaded configurations apart (their
solves differ: see :func:`ctrqp.mechanics.stages.reduced_start`)."""


def fk(samples: int = 100, seed: int = 0, json_path: str | None = None, quiet: bool = False,
       workers: int = 1, *, legacy: bool = False, baseline: str | None = None,
       preset: str = "paper") -> dict:
    """Cold and warm-started shape solves and the warm solve with J and C over a fixed random
    set (half loaded) of the robot ``preset``, with the tip error against a SciPy DOP853
    shooting reference."""
    robot = preset_robot(preset)
    cases = (sets.legacy_cases(robot, samples, seed, loaded=True) if legacy
             else sets.honest_cases(robot, samples, seed))
    rows = run_cases(_fk_case, [(c, baseline, preset) for c in cases], workers, quiet,
                     "bench fk", baseline)
    names = [pkg.__name__ for pkg in codes(baseline)]
    steps = {pkg.__name__: robot_of(pkg, preset).max_step for pkg in codes(baseline)}
    result = {"samples": samples, "seed": seed, "preset": preset, "max_step": steps,
              "set": "legacy" if legacy else "honest", **sets.fractions(cases)}
    loaded = np.array([bool(np.any(c.wrench)) for c in cases])
    halves = loaded.any() and not loaded.all()
    for j, name in enumerate(names):
        cols = [np.array(c, dtype=float) for c in zip(*[r[j] for r in rows], strict=True)]
        cols[:3] = [c * 1e3 for c in cols[:3]]
        result[name] = {key: stats(c) for (key, _), c in zip(FK_KEYS, cols, strict=True)}
        if halves:
            result[name]["warm_unloaded_ms"] = stats(cols[1][~loaded])
            result[name]["warm_loaded_ms"] = stats(cols[1][loaded])
    lines = [f"ctrqp bench fk ({result['set']} set, {preset} robot): {sets.describe(cases)} "
             f"(seed {seed}), "
             f"single thread, {_grids(steps)}",
             *_side_by_side(result, FK_KEYS + (FK_HALVES if halves else []), names)]
    return emit(result, lines, json_path, quiet)


TABLE3_STEPS = ("12mm", "9mm", "4.5mm")
"""Step bounds of the fixed-step columns of Table 3."""

HESSIAN_COLUMNS = (
    ("DP 12mm", "dp", "fixed", 0.012),
    ("DP 9mm", "dp", "fixed", 0.009),
    ("DP 4.5mm", "dp", "fixed", 0.0045),
    ("FD 12mm", "fd", "fixed", 0.012),
    ("FD 9mm", "fd", "fixed", 0.009),
    ("FD 4.5mm", "fd", "fixed", 0.0045),
    ("FD RK45", "fd", "RK45", 1e-6),
    ("FD RK23", "fd", "RK23", 1e-6),
    ("FD DOP853", "fd", "DOP853", 1e-6),
)
"""Table 3 columns: (label, method, integrator, max_step or rtol); ``fixed`` is the core's
fixed-step scheme (derivative propagation, or the paper's finite differences on its grid)."""


def _hessian_set(pkg, case, preset: str):
    """Time the Hessian set of one control step with package ``pkg``'s robot ``preset``: FK
    warm-started from the previous step's shape, then J, C, dJ, dC. ``None`` if a solve
    fails."""
    robot = robot_of(pkg, preset)
    try:
        previous = robot.solve(case.previous, case.wrench)
        t = time.perf_counter()
        shape = robot.solve(case.q, case.wrench, guess=previous)
        t_fk = time.perf_counter() - t
        kin = module(pkg, "derivatives").kinematics_at(shape, hessians=True)
        t_set = time.perf_counter() - t
    except module(pkg, "errors").CtrqpError:  # no equilibrium found: skipped
        return None
    return (t_fk, t_set, kin.rhs_evaluations + shape.rhs_evaluations), shape


def _hessian_case(args):
    case, columns, baseline, preset = args
    timings = []
    shapes = []
    for pkg in codes(baseline):
        res = _hessian_set(pkg, case, preset)
        if res is None:
            return None
        timings.append(res[0])
        shapes.append(res[1])
    out = {"set": timings}
    if not columns:
        return out
    ref = reference_kinematics(shapes[0])[1]
    for label, method, integrator, setting in columns:
        col_robot = (preset_robot(preset, setting) if integrator == "fixed"
                     else robot_of(codes(None)[0], preset))
        col_shape = col_robot.solve(case.q, case.wrench, guess=shapes[0])
        if method == "dp":
            t, res = timed(lambda s=col_shape: kinematics_at(s, hessians=True))
            dJ, dC, evals = res.dJ, res.dC, res.rhs_evaluations
        else:
            t, res = timed(lambda s=col_shape, i=integrator, r=setting: fd.paper_hessians(
                s, h=1e-6 if i == "fixed" else 1e-5, integrator=i, rtol=r),
                repeat=3 if integrator == "fixed" else 1)
            _, _, dJ, dC, evals = res
        err = max(relative_error(dJ, ref.dJ), relative_error(dC, ref.dC))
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
    for step in TABLE3_STEPS:
        dp = result["columns"][f"DP {step}"]["time_ms"]["median"]
        fdm = result["columns"][f"FD {step}"]["time_ms"]["median"]
        result[f"ratio_dp_fd_{step}"] = dp / fdm
    cols = result["columns"]
    width = 12
    return [f"Table 3 (derivatives at a solved shape) on {result['subset']} configurations, "
            f"errors against DOP853 (rtol {REFERENCE_RTOL:g}); DP: {core.INTEGRATOR}, "
            f"FD: the paper's differences on the same grid or SciPy:",
            f"{'':28}" + "".join(f"{c[0]:>{width}}" for c in HESSIAN_COLUMNS),
            f"{'median time (ms)':28}" + "".join(
                f"{cols[c[0]]['time_ms']['median']:>{width}.3g}" for c in HESSIAN_COLUMNS),
            f"{'RHS evaluations (median)':28}" + "".join(
                f"{cols[c[0]]['rhs_evaluations']['median']:>{width}.0f}"
                for c in HESSIAN_COLUMNS),
            f"{'max rel. Hessian error':28}" + "".join(
                f"{cols[c[0]]['max_rel_error']:>{width}.2e}" for c in HESSIAN_COLUMNS),
            "DP / FD time ratio (same step bound): " + ", ".join(
                f"{s}: {result[f'ratio_dp_fd_{s}']:.3f}" for s in TABLE3_STEPS)]


HESSIAN_KEYS = [("hessian_set_ms", "Hessian set (ms)"), ("fk_warm_ms", "  of which warm FK (ms)"),
                ("hessian_set_rhs_evaluations", "RHS evaluations")]


def hessian(samples: int = 1000, seed: int = 0, json_path: str | None = None,
            quiet: bool = False, workers: int = 2, subset: int = 50, *, legacy: bool = False,
            baseline: str | None = None, preset: str = "paper") -> dict:
    """The paper's Table 3: Hessian set (J, C, dJ, dC) by derivative propagation (DP) and by
    the paper's finite-difference baseline (FD), per integrator setting, side by side.

    Every one of the ``samples`` configurations times the full Hessian set of a control step
    at the default grid -- FK warm-started from the previous step's shape plus J, C, dJ, dC
    (once, as the paper's benchmark does). The first ``subset`` of them also run every column
    (derivatives at a solved shape, best of 3, SciPy columns once) and the error against the
    DOP853 reference (:func:`reference_kinematics`, outside the timed region); ``subset=0``
    skips that table. The wall time is for ``workers`` processes. ``legacy``: the first
    release's set (unloaded random joints, neighbour ``q + NEIGHBOUR``). ``preset`` names
    the robot (:data:`ctrqp.robot.PRESETS`).
    """
    if samples < 1 or subset < 0 or workers < 1:
        raise ValueError(f"need samples >= 1, subset >= 0, workers >= 1; got {samples}, "
                         f"{subset}, {workers}")
    robot = preset_robot(preset)
    if legacy:
        rng = np.random.default_rng(seed)
        cases = []
        for _ in range(samples):
            q = robot.random_q(rng)
            near = q + sets.neighbour(robot)
            cases.append(sets.Case(q=near, wrench=np.zeros(6), previous=q,
                                   overlap=sets.overlapping(robot, near)))
    else:
        cases = sets.honest_cases(robot, samples, seed)
    jobs = [(c, HESSIAN_COLUMNS if k < subset else (), baseline, preset)
            for k, c in enumerate(cases)]
    t0 = time.perf_counter()
    rows = [r for r in run_cases(_hessian_case, jobs, workers, quiet, "bench hessian", baseline)
            if r]
    wall = time.perf_counter() - t0
    names = [pkg.__name__ for pkg in codes(baseline)]
    steps = {pkg.__name__: robot_of(pkg, preset).max_step for pkg in codes(baseline)}
    result = {"samples": samples, "solved": len(rows), "seed": seed, "preset": preset,
              "max_step": steps,
              "set": "legacy" if legacy else "honest", **sets.fractions(cases),
              "subset": min(subset, len(rows)), "workers": workers, "wall_s": wall,
              "columns": {}}
    for j, name in enumerate(names):
        t_fk, t_set, ev = (np.array(v, dtype=float) for v in zip(*[r["set"][j] for r in rows],
                                                                  strict=True))
        result[name] = {"hessian_set_ms": stats(t_set * 1e3), "fk_warm_ms": stats(t_fk * 1e3),
                        "hessian_set_rhs_evaluations": stats(ev)}
    lines = [f"ctrqp bench hessian ({result['set']} set, {preset} robot): "
             f"{sets.describe(cases)} (seed {seed}),"
             f" {len(rows)} solved, {workers} worker(s), wall {wall:.1f} s"
             + (" (both codes)" if baseline else ""),
             f"Hessian set per control step (FK warm + J + C + dJ + dC, single thread; "
             f"{_grids(steps)}):", *_side_by_side(result, HESSIAN_KEYS, names)]
    if result["subset"]:
        lines += _table3(result, rows)
    return emit(result, lines, json_path, quiet)



__all__ = ["fk", "hessian"]
