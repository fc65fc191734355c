"""Benchmark of one full control step (``ctrqp bench step``).

One step = warm-started shape solve + Jacobians + Hessians (:func:`ctrqp.tasks.prepare`),
then the solver call (task rows, joint-limit weight, manipulability gradient, the solve).
Timed for TSGP and for every installed QP backend on the same configurations, interleaved
per sample so that machine noise hits all of them alike. The benchmark reports, per solver,
the median / p10 / p90 of

* ``step``: the whole step,
* ``kinematics``: the shape solve and derivative propagation,
* ``solve``: the solver call (rows, weights, gradients and the solve),
* ``backend``: the numerical solve alone (TSGP: its linear algebra; QP: the backend call as
  qpsolvers times it, i.e. without ctrqp's problem assembly),

in milliseconds. Benchmarks are not tests: nothing here asserts a time.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

__all__ = ["bench_step", "step_table"]


def _stats(values) -> dict:
    arr = np.asarray(values, dtype=np.float64) * 1e3
    if arr.size == 0:
        return {"median_ms": None, "p10_ms": None, "p90_ms": None, "n": 0}
    p10, med, p90 = np.percentile(arr, [10, 50, 90])
    return {"median_ms": float(med), "p10_ms": float(p10), "p90_ms": float(p90),
            "n": int(arr.size)}


def bench_step(samples: int = 100, seed: int = 0, *, backends=None, dt: float = 0.5,
               progress=None) -> dict:  # long: sampling, warm-up and timing in one place
    """Time ``samples`` control steps of the paper robot for TSGP and each QP backend.

    Each sample draws a configuration (exposed lengths 30..150 mm, any rotations), solves it
    cold (untimed; the previous control step's shape), perturbs it as one control step would
    (``|d alpha| <= 0.01 rad``, ``|d beta| <= 0.5 mm``) and times, per solver, a step from the
    perturbed configuration warm-started from that shape. The stack is scenario 1's: tip
    tracking toward a point 2 mm away, adaptive joint-limit weights with hard limits, and
    the joint-limit weighted tip VMI with an adaptive gain.

    ``backends`` (default: ``qpsolvers.available_solvers``) picks the QP backends;
    ``progress`` is an optional callable ``progress(done, total)``. Returns a JSON-ready
    dict: ``{"samples", "seed", "dt", "machine", "stack", "solvers": {name: {"step",
    "kinematics", "solve", "backend": {"median_ms", "p10_ms", "p90_ms", "n"}, "failures"}},
    "skipped"}``.
    """
    import qpsolvers

    from ctrqp.errors import ConvergenceError, CtrqpError
    from ctrqp.robot import paper_robot
    from ctrqp.solvers import QP, TSGP
    from ctrqp.tasks import JointLimits, Manipulability, TipPosition, prepare

    if not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    robot = paper_robot()
    rng = np.random.default_rng(seed)
    names = list(qpsolvers.available_solvers if backends is None else backends)
    solvers = [TSGP()] + [QP(name) for name in names]
    tip = TipPosition(None)
    stack = [tip, JointLimits(robot), Manipulability("vmi", gain=2.0, adaptive=True,
                                                     weighted=True)]
    times: dict[str, dict[str, list[float]]] = {
        s.name: {"step": [], "kinematics": [], "solve": [], "backend": []} for s in solvers}
    failures = {s.name: 0 for s in solvers}
    skipped = 0

    def one(solver, q, guess):
        t0 = time.perf_counter()
        kin = prepare(robot, q, stack, guess=guess)
        t1 = time.perf_counter()
        result = solver.solve(kin, stack, dt)
        t2 = time.perf_counter()
        return t1 - t0, t2 - t1, t2 - t0, result

    # warm-up: numba dispatch, backend imports
    q0 = robot.q_from(alpha=[0.0, 2.0, -1.0], gamma=[0.06, 0.05, 0.04])
    shape0 = robot.solve(q0)
    tip.set_target(shape0.tip_position + np.array([0.002, 0.0, 0.0]))
    for solver in solvers:
        one(solver, q0, shape0)

    done = 0
    while done < samples:
        q = robot.random_q(rng, gamma_range=(0.03, 0.15))
        try:
            shape = robot.solve(q)
        except ConvergenceError:
            skipped += 1
            continue
        direction = rng.normal(size=3)
        tip.set_target(shape.tip_position + 0.002 * direction / np.linalg.norm(direction))
        dq = np.empty(robot.dof)
        dq[0::2] = rng.uniform(-0.01, 0.01, robot.n)
        dq[1::2] = rng.uniform(-5e-4, 5e-4, robot.n)
        q1 = q + dq
        q1[1::2] = np.minimum(q1[1::2], 0.0)
        try:
            robot.check_q(q1, strict=True)
        except CtrqpError:
            skipped += 1
            continue
        for solver in solvers:
            try:
                t_kin, t_solve, t_step, result = one(solver, q1, shape)
            except CtrqpError:
                failures[solver.name] += 1
                continue
            rec = times[solver.name]
            rec["kinematics"].append(t_kin)
            rec["solve"].append(t_solve)
            rec["step"].append(t_step)
            rec["backend"].append(result.backend_time)
        done += 1
        if progress is not None:
            progress(done, samples)

    return {
        "samples": int(samples),
        "seed": int(seed),
        "dt": float(dt),
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "python": platform.python_version(), "numpy": np.__version__,
                    "cpus": os.cpu_count(),
                    "omp_num_threads": os.environ.get("OMP_NUM_THREADS")},
        "stack": ["TipPosition(2 mm, gain 1)", "JointLimits(adaptive, hard)",
                  "Manipulability('vmi', weighted, adaptive, gain 2)"],
        "solvers": {name: {**{k: _stats(v) for k, v in rec.items()},
                           "failures": failures[name]} for name, rec in times.items()},
        "skipped": skipped,
    }


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.3f}"


def step_table(data: dict) -> str:
    """The table ``ctrqp bench step`` prints."""
    hdr = (f"{'solver':<16}{'step ms':>10}{'p10':>8}{'p90':>8}{'kinem. ms':>11}"
           f"{'solve ms':>10}{'backend ms':>12}{'fail':>6}")
    lines = [hdr, "-" * len(hdr)]
    for name, rec in data["solvers"].items():
        def med(key, rec=rec):
            return _fmt(rec[key]["median_ms"])
        lines.append(f"{name:<16}{med('step'):>10}{_fmt(rec['step']['p10_ms']):>8}"
                     f"{_fmt(rec['step']['p90_ms']):>8}{med('kinematics'):>11}"
                     f"{med('solve'):>10}{med('backend'):>12}{rec['failures']:>6}")
    return "\n".join(lines)
