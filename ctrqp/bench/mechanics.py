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

import dataclasses
import importlib
import json
import multiprocessing
import time
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from ctrqp import finite_difference as fd
from ctrqp.bench import sets
from ctrqp.derivatives import kinematics_at, propagate
from ctrqp.errors import CtrqpError
from ctrqp.mechanics import core
from ctrqp.mechanics.adaptive import evaluate_adaptive
from ctrqp.robot import paper_robot

REFERENCE_RTOL = 1e-10
"""Relative tolerance of the SciPy DOP853 reference (absolute: ``1e-2`` of it)."""


def _stats(values) -> dict:
    a = np.asarray(values, dtype=float)
    return {"median": float(np.median(a)), "p10": float(np.percentile(a, 10)),
            "p90": float(np.percentile(a, 90)), "max": float(a.max())}


def _timed(fn: Callable, repeat: int = 3):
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
    """
    import ctrqp

    out = [ctrqp]
    if baseline:
        out.append(importlib.import_module(baseline))
    return out


def _module(pkg, name: str):
    """Submodule ``name`` of package ``pkg`` (this ctrqp or a baseline copy)."""
    return importlib.import_module(f"{pkg.__name__}.{name}")


def robot_of(pkg):
    """The paper robot of package ``pkg`` at the step bound its core recommends
    (``core.STEP_BOUND``; a release without one: its default)."""
    step = getattr(_module(pkg, "mechanics.core"), "STEP_BOUND", None)
    return pkg.paper_robot() if step is None else pkg.paper_robot(max_step=step)


def reference_solution(robot, q, w, yu, rtol: float = REFERENCE_RTOL):
    """``(y_u(0), tip position)`` by shooting with SciPy DOP853 from ``yu`` (Newton on the
    adaptive first-order jets, down to a residual of 1e-12)."""
    S1 = core.unknown_seeds(robot.n)
    for _ in range(10):
        Y, b, _ = evaluate_adaptive(robot, q, w, yu, S1, method="DOP853", rtol=rtol,
                                    atol=rtol * 1e-2)
        if np.abs(b[:, 0]).max() < 1e-12:
            break
        yu = yu - np.linalg.solve(b[:, 1:], b[:, 0])
    return yu, Y[9:12, 0].copy()


def reference_kinematics(shape, *, hessians: bool = True, rtol: float = REFERENCE_RTOL):
    """The tip position and the kinematics (J, C and with ``hessians`` dJ, dC) of the
    equilibrium next to ``shape``, everything integrated by SciPy DOP853 at ``rtol``: the same
    derivative propagation (:func:`ctrqp.derivatives.propagate`) on an independent
    integrator."""
    robot = shape.robot
    q, w = shape.q, shape.wrench
    yu, tip = reference_solution(robot, q, w, shape.y_u0, rtol)
    ref = dataclasses.replace(shape, y_u0=yu, _bc=[])

    def integrate(S1, R, pts):
        Y, b, evals = evaluate_adaptive(robot, q, w, yu, S1, R, method="DOP853", rtol=rtol,
                                        atol=rtol * 1e-2)
        return Y, b, np.zeros((0, *Y.shape)), evals

    return tip, propagate(ref, integrate, hessians=hessians)


def _rel(a, b) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


def errors(tip, kin, ref_tip, ref) -> dict:
    """Tip error (m) and the relative errors ``max |X - X_ref| / max |X_ref|`` of J, C (and
    dJ, dC when both have them)."""
    out = {"tip": float(np.linalg.norm(tip - ref_tip)), "J": _rel(kin.J, ref.J),
           "C": _rel(kin.C, ref.C)}
    if kin.dJ is not None and ref.dJ is not None:
        out["dJ"] = _rel(kin.dJ, ref.dJ)
        out["dC"] = _rel(kin.dC, ref.dC)
    return out


def warm_up(baseline: str | None = None) -> None:
    """Compile / load every kernel the benchmarks time (a cold and a warm loaded solve, the
    Hessian set) in this process, for this ctrqp and the baseline."""
    for pkg in codes(baseline):
        robot = robot_of(pkg)
        q = robot.q_from([0.3, 2.0, -1.0], [0.0251, 0.0203, 0.0752])
        w = [0.05, -0.1, -0.2, 0.0, 0.0, 0.0]
        shape = robot.solve(q, w)
        shape = robot.solve(q + 1e-3, w, guess=shape)
        _module(pkg, "derivatives").kinematics_at(shape, hessians=True, points=[0.05])


def _run(fn, cases, workers: int, quiet: bool, desc: str, baseline: str | None = None):
    """``fn`` over ``cases`` in order, on ``workers`` processes (each warmed up first)."""
    if workers <= 1:
        warm_up(baseline)
        return [fn(c) for c in tqdm(cases, desc=desc, disable=quiet)]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(workers, initializer=warm_up, initargs=(baseline,)) as pool:
        return list(tqdm(pool.imap(fn, cases, chunksize=max(1, len(cases) // (20 * workers))),
                         total=len(cases), desc=desc, disable=quiet))


def _emit(result: dict, lines: list[str], json_path: str | None, quiet: bool) -> dict:
    if not quiet:
        print("\n".join(lines))
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(result, fh, indent=2)
    return result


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


def _fk_code(pkg, case):
    """Timings of one configuration with package ``pkg``: cold solve, warm solve, warm solve
    with J and C; RHS evaluations, iterations, the warm tip and its ``y_u(0)``."""
    robot = robot_of(pkg)
    kin_at = _module(pkg, "derivatives").kinematics_at
    q, w = case.q, case.wrench
    previous = robot.solve(case.previous, w)
    cold_t, cold = _timed(lambda: robot.solve(q, w))
    warm_t, warm = _timed(lambda: robot.solve(q, w, guess=previous))
    jc_t, _ = _timed(lambda: kin_at(robot.solve(q, w, guess=previous)))
    return (cold_t, warm_t, jc_t, cold.rhs_evaluations, warm.rhs_evaluations, warm.iterations,
            warm.tip_position, warm.y_u0)


def _fk_case(args):
    case, baseline = args
    out = [_fk_code(pkg, case) for pkg in codes(baseline)]
    _, ref_tip = reference_solution(paper_robot(), case.q, case.wrench, out[0][7])
    return [(*r[:6], float(np.linalg.norm(r[6] - ref_tip))) for r in out]


FK_KEYS = [("cold_ms", "cold solve (ms)"), ("warm_ms", "warm solve (ms)"),
           ("fk_j_c_ms", "warm solve + J + C (ms)"),
           ("rhs_evaluations_cold", "RHS evals, cold"),
           ("rhs_evaluations_warm", "RHS evals, warm"),
           ("warm_iterations", "iterations, warm"),
           ("tip_error_m", "tip error vs DOP853 (m)")]


def fk(samples: int = 100, seed: int = 0, json_path: str | None = None, quiet: bool = False,
       workers: int = 1, *, legacy: bool = False, baseline: str | None = None) -> dict:
    """Cold and warm-started shape solves and the warm solve with J and C over a fixed random
    set (half loaded), with the tip error against a SciPy DOP853 shooting reference."""
    robot = paper_robot()
    cases = (sets.legacy_cases(robot, samples, seed, loaded=True) if legacy
             else sets.honest_cases(robot, samples, seed))
    rows = _run(_fk_case, [(c, baseline) for c in cases], workers, quiet, "bench fk", baseline)
    names = [pkg.__name__ for pkg in codes(baseline)]
    steps = {pkg.__name__: robot_of(pkg).max_step for pkg in codes(baseline)}
    result = {"samples": samples, "seed": seed, "max_step": steps,
              "set": "legacy" if legacy else "honest", **sets.fractions(cases)}
    for j, name in enumerate(names):
        cols = [np.array(c, dtype=float) for c in zip(*[r[j] for r in rows], strict=True)]
        cols[:3] = [c * 1e3 for c in cols[:3]]
        result[name] = {key: _stats(c) for (key, _), c in zip(FK_KEYS, cols, strict=True)}
    lines = [f"ctrqp bench fk ({result['set']} set): {sets.describe(cases)} (seed {seed}), "
             f"single thread, {_grids(steps)}",
             *_side_by_side(result, FK_KEYS, names)]
    return _emit(result, lines, json_path, quiet)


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


def _hessian_set(pkg, case):
    """Time the Hessian set of one control step with package ``pkg``: FK warm-started from
    the previous step's shape, then J, C, dJ, dC. ``None`` if a solve fails."""
    robot = robot_of(pkg)
    try:
        previous = robot.solve(case.previous, case.wrench)
        t = time.perf_counter()
        shape = robot.solve(case.q, case.wrench, guess=previous)
        t_fk = time.perf_counter() - t
        kin = _module(pkg, "derivatives").kinematics_at(shape, hessians=True)
        t_set = time.perf_counter() - t
    except _module(pkg, "errors").CtrqpError:  # no equilibrium found: skipped
        return None
    return (t_fk, t_set, kin.rhs_evaluations + shape.rhs_evaluations), shape


def _hessian_case(args):
    case, columns, baseline = args
    timings = []
    shapes = []
    for pkg in codes(baseline):
        res = _hessian_set(pkg, case)
        if res is None:
            return None
        timings.append(res[0])
        shapes.append(res[1])
    out = {"set": timings}
    if not columns:
        return out
    ref = reference_kinematics(shapes[0])[1]
    for label, method, integrator, setting in columns:
        col_robot = (paper_robot(max_step=setting) if integrator == "fixed"
                     else robot_of(codes(None)[0]))
        col_shape = col_robot.solve(case.q, case.wrench, guess=shapes[0])
        if method == "dp":
            t, res = _timed(lambda s=col_shape: kinematics_at(s, hessians=True))
            dJ, dC, evals = res.dJ, res.dC, res.rhs_evaluations
        else:
            t, res = _timed(lambda s=col_shape, i=integrator, r=setting: fd.paper_hessians(
                s, h=1e-6 if i == "fixed" else 1e-5, integrator=i, rtol=r),
                repeat=3 if integrator == "fixed" else 1)
            _, _, dJ, dC, evals = res
        err = max(_rel(dJ, ref.dJ), _rel(dC, ref.dC))
        out[label] = (t, evals, err)
    return out


def _table3(result: dict, rows: list) -> list[str]:
    """Fill ``result["columns"]`` and the DP / FD ratios from the subset's rows; the table."""
    for label, method, integrator, setting in HESSIAN_COLUMNS:
        vals = [r[label] for r in rows if label in r]
        t, ev, err = (np.array(v, dtype=float) for v in zip(*vals, strict=True))
        result["columns"][label] = {
            "method": method, "integrator": integrator, "setting": setting,
            "configurations": len(vals), "time_ms": _stats(t * 1e3),
            "rhs_evaluations": _stats(ev), "max_rel_error": float(err.max())}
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
            baseline: str | None = None) -> dict:
    """The paper's Table 3: Hessian set (J, C, dJ, dC) by derivative propagation (DP) and by
    the paper's finite-difference baseline (FD), per integrator setting, side by side.

    Every one of the ``samples`` configurations times the full Hessian set of a control step
    at the default grid -- FK warm-started from the previous step's shape plus J, C, dJ, dC
    (once, as the paper's benchmark does). The first ``subset`` of them also run every column
    (derivatives at a solved shape, best of 3, SciPy columns once) and the error against the
    DOP853 reference (:func:`reference_kinematics`, outside the timed region); ``subset=0``
    skips that table. The wall time is for ``workers`` processes. ``legacy``: the first
    release's set (unloaded random joints, neighbour ``q + NEIGHBOUR``).
    """
    if samples < 1 or subset < 0 or workers < 1:
        raise ValueError(f"need samples >= 1, subset >= 0, workers >= 1; got {samples}, "
                         f"{subset}, {workers}")
    robot = paper_robot()
    if legacy:
        rng = np.random.default_rng(seed)
        cases = []
        for _ in range(samples):
            q = robot.random_q(rng)
            cases.append(sets.Case(q=q + sets.NEIGHBOUR, wrench=np.zeros(6), previous=q,
                                   overlap=sets.overlapping(robot, q + sets.NEIGHBOUR)))
    else:
        cases = sets.honest_cases(robot, samples, seed)
    jobs = [(c, HESSIAN_COLUMNS if k < subset else (), baseline) for k, c in enumerate(cases)]
    t0 = time.perf_counter()
    rows = [r for r in _run(_hessian_case, jobs, workers, quiet, "bench hessian", baseline)
            if r]
    wall = time.perf_counter() - t0
    names = [pkg.__name__ for pkg in codes(baseline)]
    steps = {pkg.__name__: robot_of(pkg).max_step for pkg in codes(baseline)}
    result = {"samples": samples, "solved": len(rows), "seed": seed, "max_step": steps,
              "set": "legacy" if legacy else "honest", **sets.fractions(cases),
              "subset": min(subset, len(rows)), "workers": workers, "wall_s": wall,
              "columns": {}}
    for j, name in enumerate(names):
        t_fk, t_set, ev = (np.array(v, dtype=float) for v in zip(*[r["set"][j] for r in rows],
                                                                  strict=True))
        result[name] = {"hessian_set_ms": _stats(t_set * 1e3), "fk_warm_ms": _stats(t_fk * 1e3),
                        "hessian_set_rhs_evaluations": _stats(ev)}
    lines = [f"ctrqp bench hessian ({result['set']} set): {sets.describe(cases)} (seed {seed}),"
             f" {len(rows)} solved, {workers} worker(s), wall {wall:.1f} s"
             + (" (both codes)" if baseline else ""),
             f"Hessian set per control step (FK warm + J + C + dJ + dC, single thread; "
             f"{_grids(steps)}):", *_side_by_side(result, HESSIAN_KEYS, names)]
    if result["subset"]:
        lines += _table3(result, rows)
    return _emit(result, lines, json_path, quiet)


ACCURACY_STEPS = (0.012, 0.009, 0.006, 0.004, 0.003, 0.002)
"""Step bounds (m) of the accuracy study."""


def _accuracy_case(args):
    case, steps, baseline = args
    robot = paper_robot()
    try:
        previous = robot.solve(case.previous, case.wrench)
        shape = robot.solve(case.q, case.wrench, guess=previous)
    except CtrqpError:
        return None
    ref_tip, ref = reference_kinematics(shape)
    out = {}
    for pkg in codes(baseline):
        kin_at = _module(pkg, "derivatives").kinematics_at
        for step in steps:
            r = pkg.paper_robot(max_step=step)
            s = r.solve(case.q, case.wrench, guess=r.solve(case.previous, case.wrench))
            out[(pkg.__name__, step)] = errors(s.tip_position, kin_at(s, hessians=True),
                                               ref_tip, ref)
    return out


def accuracy(samples: int = 30, seed: int = 0, steps=ACCURACY_STEPS, json_path: str | None = None,
             quiet: bool = False, workers: int = 2, *, baseline: str | None = None) -> dict:
    """The README's accuracy table: max over the honest set of the tip error (m) and the
    relative errors of J, C, dJ, dC against the DOP853 reference (rtol 1e-10), per step bound
    (and for the baseline package on the same configurations)."""
    cases = sets.honest_cases(paper_robot(), samples, seed)
    rows = [r for r in _run(_accuracy_case, [(c, tuple(steps), baseline) for c in cases],
                            workers, quiet, "bench accuracy", baseline) if r]
    names = [pkg.__name__ for pkg in codes(baseline)]
    keys = ("tip", "J", "C", "dJ", "dC")
    result = {"samples": samples, "seed": seed, "solved": len(rows), **sets.fractions(cases),
              "reference": f"DOP853 rtol {REFERENCE_RTOL:g}", "table": {}}
    lines = [f"accuracy against DOP853 (rtol {REFERENCE_RTOL:g}), max over {len(rows)} of "
             f"{sets.describe(cases)} (seed {seed}):",
             f"{'code':14}{'max_step':>10}" + "".join(f"{k:>10}" for k in keys)]
    for name in names:
        for step in steps:
            worst = {k: max(r[(name, step)][k] for r in rows) for k in keys}
            result["table"][f"{name} {step * 1e3:g}mm"] = worst
            lines.append(f"{name:14}{step * 1e3:>8g}mm" + "".join(f"{worst[k]:>10.2e}"
                                                                  for k in keys))
    return _emit(result, lines, json_path, quiet)


__all__ = ["accuracy", "codes", "errors", "fk", "hessian", "reference_kinematics",
           "reference_solution", "robot_of", "warm_up"]
