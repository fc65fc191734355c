"""Flop counts and rates of the kernel passes (``ctrqp bench flops``).

For each configuration of the honest set (:mod:`ctrqp.bench.sets`) three library calls of a
control step are recorded (:func:`ctrqp.bench.counting.record`): the warm FK (the shape
solve warm-started from the previous step's shape), FK + J + C (that solve and the first-order
pass) and the Hessian set (that solve and both passes, as ``ctrqp bench hessian`` times it).
Every kernel call they make is counted (:func:`ctrqp.bench.counting.count`, which also checks
that the Python replay computes what the compiled kernel does) and timed compiled (best of 5
on a copy of its inputs); the whole library calls are timed too (best of 3, each with its own
solve). Rates are total flop over total time across the set; single thread.
"""

from __future__ import annotations

import warnings

import numpy as np
from tqdm import tqdm

from ctrqp.bench import sets
from ctrqp.bench.common import emit, stats, timed
from ctrqp.bench.counting import KernelCall, count, record, time_call
from ctrqp.derivatives import kinematics_at
from ctrqp.errors import CtrqpError, CtrqpWarning
from ctrqp.mechanics.jets import pair_count
from ctrqp.robot import preset as preset_robot

__all__ = ["OPERATIONS", "bench_flops", "pass_label"]

OPERATIONS = ("warm FK", "FK + J + C", "Hessian set")
"""The library calls of a control step whose kernels are counted, in order."""

_NAMES = {
    "ctrqp.mechanics.core.chord": "chord iterations (values)",
    "ctrqp.mechanics.core.newton": "Newton iterations (values + first order along y_u(0))",
    "ctrqp.mechanics.stability.jacobi_count": "stability test (Jacobi fields)",
    "ctrqp.mechanics.stability.jacobi_count_at": "stability test (fields of the J pass)",
    "ctrqp.derivatives.first_pass": "eliminate y_u(0): J, C",
    "ctrqp.derivatives.second_pass": "eliminate y_u(0): dJ, dC",
}


def pass_label(call: KernelCall) -> str:
    """What a kernel call computes, for the table: the pass of an integration by its order
    and directions, other kernels by name."""
    if call.name in ("ctrqp.mechanics.core.evaluate_nodes", "ctrqp.mechanics.core.evaluate"):
        M, R = call.args[4].shape[1], call.args[5]
        if M == 0:
            return "integration, values"
        if R == 0:
            return f"integration, first order along {M}"
        return f"integration, second order ({M} directions, {pair_count(M, R)} pairs)"
    return _NAMES.get(call.name, call.name)


def _operations(robot, case):
    """The three library calls of :data:`OPERATIONS` at ``case``, as functions."""
    previous = robot.solve(case.previous, case.wrench)

    def solve():
        return robot.solve(case.q, case.wrench, guess=previous)

    return (solve, lambda: kinematics_at(solve(), hessians=False),
            lambda: kinematics_at(solve(), hessians=True))


def _key(call: KernelCall) -> tuple:
    return (call.name, *(a.tobytes() if isinstance(a, np.ndarray) else a for a in call.args))


def _case(robot, case, memo: dict) -> dict | None:
    """Per operation: its time and its kernel calls' (label, counts, time)."""
    try:
        ops = _operations(robot, case)
        for op in ops:
            op()  # compiles what this case needs before recording
    except CtrqpError:
        return None
    out = {}
    for name, op in zip(OPERATIONS, ops, strict=True):
        calls = []
        for call in record(op):
            key = _key(call)
            if key not in memo:
                memo[key] = count(call)
            calls.append((pass_label(call), memo[key], time_call(call)))
        out[name] = (timed(op)[0], calls)
    return out


def _pass_rows(rows: list[dict]) -> dict:
    """Per kernel pass of the Hessian set: calls per configuration, kflop and RHS evaluations
    per call, flop per RHS evaluation, time per call, rate."""
    by: dict[str, list] = {}
    for r in rows:
        for label, counts, t in r["Hessian set"][1]:
            by.setdefault(label, []).append((counts["flop"], counts["rhs"], counts["special"], t))
    out = {}
    for label, vals in by.items():
        f, rhs, sp, t = (np.array(v, dtype=float) for v in zip(*vals, strict=True))
        out[label] = {"calls_per_configuration": len(vals) / len(rows),
                      "kflop": stats(f / 1e3), "rhs_evaluations": stats(rhs),
                      "special_calls": stats(sp),
                      "flop_per_rhs_evaluation": float(f.sum() / rhs.sum()) if rhs.sum() else None,
                      "time_us": stats(t * 1e6), "gflops": float(f.sum() / t.sum() / 1e9)}
    return out


def _operation_rows(rows: list[dict]) -> dict:
    """Per operation: Mflop, time, rate, and the share of its time spent in the kernels."""
    out = {}
    for name in OPERATIONS:
        f = np.array([sum(c[1]["flop"] for c in r[name][1]) for r in rows], dtype=float)
        t = np.array([r[name][0] for r in rows])
        tk = np.array([sum(c[2] for c in r[name][1]) for r in rows])
        out[name] = {"mflop": stats(f / 1e6), "time_ms": stats(t * 1e3),
                     "gflops": float(f.sum() / t.sum() / 1e9),
                     "kernel_share": float(tk.sum() / t.sum())}
    return out


def _table(result: dict) -> list[str]:
    lines = [f"{'kernel pass (Hessian set)':54}{'calls':>6}{'kflop':>9}{'RHS evals':>10}"
             f"{'flop/RHS':>9}{'time us':>9}{'GFlop/s':>9}"]
    for label, p in result["passes"].items():
        per = p["flop_per_rhs_evaluation"]
        rhs = p["rhs_evaluations"]["median"]
        lines.append(f"{label:54}{p['calls_per_configuration']:>6.2g}"
                     f"{p['kflop']['median']:>9.1f}{f'{rhs:.0f}' if per else '-':>10}"
                     f"{f'{per:.0f}' if per else '-':>9}"
                     f"{p['time_us']['median']:>9.1f}{p['gflops']:>9.2f}")
    lines.append(f"{'library call (Python included)':54}{'':>6}{'Mflop':>9}{'':>10}{'':>9}"
                 f"{'time ms':>9}{'GFlop/s':>9}{'in kernels':>11}")
    for name, o in result["operations"].items():
        lines.append(f"{name:54}{'':>6}{o['mflop']['median']:>9.3f}{'':>10}{'':>9}"
                     f"{o['time_ms']['median']:>9.3f}{o['gflops']:>9.2f}"
                     f"{o['kernel_share']:>10.0%}")
    return lines


def bench_flops(samples: int = 10, seed: int = 0, json_path: str | None = None,
                quiet: bool = False, *, preset: str = "paper") -> dict:
    """Flops and GFlop/s of each kernel pass of the Hessian set and of the three library calls
    of :data:`OPERATIONS` on ``samples`` honest configurations of robot ``preset`` (medians per
    call; rates over the whole set). Counting replays the kernels in Python: about 5 s per
    configuration."""
    robot = preset_robot(preset)
    cases = sets.honest_cases(robot, samples, seed)
    memo: dict = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CtrqpWarning)
        rows = [r for r in (_case(robot, c, memo)
                            for c in tqdm(cases, desc="bench flops", disable=quiet)) if r]
    if not rows:
        raise CtrqpError("bench flops: no configuration of the set could be solved")
    result = {"samples": samples, "solved": len(rows), "seed": seed, "preset": preset,
              "max_step": robot.max_step, **sets.fractions(cases),
              "passes": _pass_rows(rows), "operations": _operation_rows(rows)}
    lines = [f"ctrqp bench flops (honest set, {preset} robot): {sets.describe(cases)} "
             f"(seed {seed}), {len(rows)} solved, single thread, max_step "
             f"{robot.max_step * 1e3:g} mm; flops counted by replaying each kernel call "
             f"(+ - * / sqrt; medians per call, rates over the set)", *_table(result)]
    return emit(result, lines, json_path, quiet)
