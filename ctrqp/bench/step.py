"""Benchmark of one full control step (``ctrqp bench step``).

One step = warm-started shape solve + Jacobians + Hessians + the elastic-stability test the
loop records, as the control loop does them (:func:`loop_kinematics`; a release without it:
:func:`ctrqp.tasks.prepare`), then the solver call (task rows, joint-limit weight,
manipulability gradient, the solve).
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

import importlib
import inspect
import os
import platform
import time

import numpy as np

from ctrqp.bench import sets
from ctrqp.bench.common import codes, robot_of, warm_up

__all__ = ["bench_step", "loop_kinematics", "previous_step", "step_table"]


def _stats(values) -> dict:
    arr = np.asarray(values, dtype=np.float64) * 1e3
    if arr.size == 0:
        return {"median_ms": None, "p10_ms": None, "p90_ms": None, "n": 0}
    p10, med, p90 = np.percentile(arr, [10, 50, 90])
    return {"median_ms": float(med), "p10_ms": float(p10), "p90_ms": float(p90),
            "n": int(arr.size)}


def _loop_configuration(pkg):
    """Package ``pkg``'s ``Configuration`` where its control loop steps configurations
    (``Configuration(..., check_stability)``), else ``None`` (an older release)."""
    config = getattr(pkg, "Configuration", None)
    if config is None or "check_stability" not in inspect.signature(config).parameters:
        return None
    return config


def loop_kinematics(pkg):
    """The kinematics of one step of package ``pkg``'s control loop: from the previous
    step's configuration (``guess``, see :func:`previous_step`) integrated to ``q`` -- a
    warm start without the test at construction -- the stack's kinematics, then the shape's
    Jacobi test (recorded per step; read from the first-order pass). ``guess`` may also be a
    shape (a configuration warm-started from it). A release without
    ``Configuration(..., check_stability)`` gets its ``tasks.prepare`` (which tests at
    construction, where it tests at all)."""
    tasks = importlib.import_module(f"{pkg.__name__}.tasks")
    config = _loop_configuration(pkg)
    if config is None:
        return tasks.prepare

    def prepare(robot, q, stack, wrench=None, guess=None):
        if isinstance(guess, config):
            cfg = guess.integrate(q - guess.q, 1.0)
        else:
            cfg = config(robot, q, wrench, guess=guess, check_stability=False)
        kin = tasks.stack_kinematics(cfg, stack)
        _ = cfg.shape.jacobi_test
        return kin

    return prepare


def previous_step(code, q, wrench):
    """The previous control step's state for :func:`loop_kinematics`: its configuration
    with the stack's kinematics computed (as the loop left it), or for a release without
    such configurations its shape; ``(state, its tip)``."""
    pkg = code["pkg"]
    config = _loop_configuration(pkg)
    if config is None:
        shape = code["robot"].solve(q, wrench)
        return shape, shape.tip_position
    cfg = config(code["robot"], q, wrench, check_stability=False)
    importlib.import_module(f"{pkg.__name__}.tasks").stack_kinematics(cfg, code["stack"])
    return cfg, cfg.shape.tip_position


def _setup(pkg, backends, suffix: str, preset: str):
    """Robot ``preset``, tip task, stack and solvers of package ``pkg`` (this ctrqp or a
    baseline copy) for the benchmark; solver names get ``suffix``."""
    tasks = importlib.import_module(f"{pkg.__name__}.tasks")
    solvers_mod = importlib.import_module(f"{pkg.__name__}.solvers")
    robot = robot_of(pkg, preset)
    tip = tasks.TipPosition(None)
    stack = [tip, tasks.JointLimits(robot),
             tasks.Manipulability("vmi", gain=2.0, adaptive=True, weighted=True)]
    solvers = [(s.name + suffix, s) for s in
               [solvers_mod.TSGP()] + [solvers_mod.QP(name) for name in backends]]
    if not suffix:  # this release: the paper's closed form next to the limit-safe default
        solvers.insert(1, ("tsgp (limits=False)", solvers_mod.TSGP(limits=False)))
    return {"pkg": pkg, "robot": robot, "tip": tip, "stack": stack, "prepare": loop_kinematics(pkg),
            "solvers": solvers,
            "error": importlib.import_module(f"{pkg.__name__}.errors").CtrqpError}


def _one(code, solver, q, w, guess, dt):
    """One timed control step: ``(kinematics, solve, step)`` seconds, the result and the
    method of the warm solve."""
    t0 = time.perf_counter()
    kin = code["prepare"](code["robot"], q, code["stack"], wrench=w, guess=guess)
    t1 = time.perf_counter()
    result = solver.solve(kin, code["stack"], dt)
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, t2 - t0, result, kin.shape.method


def _legacy_cases(robot, samples: int, rng):
    """The first release's set: exposed lengths 30..150 mm, unloaded, a step of
    ``|d alpha| <= 0.01 rad``, ``|d beta| <= 0.5 mm``; yields ``(case, skipped)``."""
    from ctrqp.errors import CtrqpError

    done = 0
    while done < samples:
        q = robot.random_q(rng, gamma_range=(0.03, 0.15))
        try:
            robot.solve(q)
        except CtrqpError:
            yield None
            continue
        dq = np.empty(robot.dof)
        dq[0::2] = rng.uniform(-0.01, 0.01, robot.n)
        dq[1::2] = rng.uniform(-5e-4, 5e-4, robot.n)
        q1 = q + dq
        q1[1::2] = np.minimum(q1[1::2], 0.0)
        try:
            robot.check_q(q1, strict=True)
        except CtrqpError:
            yield None
            continue
        done += 1
        yield sets.Case(q=q1, wrench=np.zeros(6), previous=q, overlap=sets.overlapping(robot, q1))


def bench_step(samples: int = 100, seed: int = 0, *, backends=None, dt: float = 0.5,
               progress=None, legacy: bool = False, baseline: str | None = None,
               preset: str = "paper") -> dict:  # long: sets, warm-up, interleaved timing
    """Time ``samples`` control steps of the robot ``preset`` (default the paper's; see
    :data:`ctrqp.robot.PRESETS`) for TSGP and each QP backend.

    The configurations are the honest set of :mod:`ctrqp.bench.sets` with exposed lengths
    30..150 mm (the stack has hard joint limits): the previous control step's configuration
    and its kinematics are computed (untimed, :func:`previous_step`) and the step to the
    configuration, integrated from it as the loop does (:func:`loop_kinematics`), is timed
    per solver. ``legacy``: the first release's set (unloaded; the shape of a random
    configuration, then a step of ``|d alpha| <= 0.01 rad``, ``|d beta| <= 0.5 mm`` from
    it). The stack is scenario 1's: tip tracking toward a point 2 mm from the previous tip,
    adaptive joint-limit weights with hard limits, and the joint-limit weighted tip VMI with
    an adaptive gain. ``baseline`` names a copy of an earlier ctrqp (see
    :func:`ctrqp.bench.common.codes`) whose solvers run interleaved on the same
    configurations (names suffixed ``" (baseline)"``).

    ``backends`` (default: ``qpsolvers.available_solvers``) picks the QP backends;
    ``progress`` is an optional callable ``progress(done, total)``. Returns a JSON-ready
    dict: ``{"samples", "seed", "dt", "set", "overlap", "loaded", "machine", "stack",
    "solvers": {name: {"step", "kinematics", "solve", "backend": {"median_ms", "p10_ms",
    "p90_ms", "n"}, "failures"}}, "skipped", "warm_methods": {code: {method: count}}}`` (how
    each code's warm solves finished: chord iterations, Newton, ...).
    """
    import qpsolvers

    if not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    names = list(qpsolvers.available_solvers if backends is None else backends)
    setups = [_setup(pkg, names, "" if k == 0 else " (baseline)", preset)
              for k, pkg in enumerate(codes(baseline))]
    robot = setups[0]["robot"]
    rng = np.random.default_rng(seed)
    times: dict[str, dict[str, list[float]]] = {
        name: {"step": [], "kinematics": [], "solve": [], "backend": []}
             for code in setups for name, _ in code["solvers"]}
    failures = dict.fromkeys(times, 0)
    methods: dict[str, dict[str, int]] = {}  # the warm solves' methods, per code

    # warm-up: numba dispatch (chord and Newton paths), backend imports
    warm_up(baseline)
    for code in setups:
        n = code["robot"].n
        q0 = code["robot"].q_from(alpha=[0.0, 2.0, -1.0, 0.5][:n],
                                  gamma=[0.06, 0.05, 0.04, 0.04][:n])
        shape0 = code["robot"].solve(q0)
        code["tip"].set_target(shape0.tip_position + np.array([0.002, 0.0, 0.0]))
        for _, solver in code["solvers"]:
            _one(code, solver, q0 + 1e-3, None, shape0, dt)

    if legacy:
        drawn = list(_legacy_cases(robot, samples, rng))
        cases = [c for c in drawn if c is not None]
        skipped = len(drawn) - len(cases)
    else:
        cases = sets.honest_cases(robot, samples, seed, gamma_range=(0.03, 0.15))
        skipped = 0
    for done, case in enumerate(cases, start=1):
        direction = rng.normal(size=3)
        direction *= 0.002 / np.linalg.norm(direction)
        for code in setups:
            try:
                previous, tip = previous_step(code, case.previous, case.wrench)
            except code["error"]:
                for name, _ in code["solvers"]:
                    failures[name] += 1
                continue
            code["tip"].set_target(tip + direction)
            for name, solver in code["solvers"]:
                try:
                    t_kin, t_solve, t_step, result, method = _one(
                        code, solver, case.q, case.wrench, previous, dt)
                except code["error"]:
                    failures[name] += 1
                    continue
                if name == code["solvers"][0][0]:  # one count per code and configuration
                    counts = methods.setdefault(code["pkg"].__name__, {})
                    counts[method] = counts.get(method, 0) + 1
                rec = times[name]
                rec["kinematics"].append(t_kin)
                rec["solve"].append(t_solve)
                rec["step"].append(t_step)
                rec["backend"].append(result.backend_time)
        if progress is not None:
            progress(done, samples)

    return {
        "samples": int(samples),
        "seed": int(seed),
        "preset": preset,
        "dt": float(dt),
        "set": "legacy" if legacy else "honest",
        **sets.fractions(cases),
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "python": platform.python_version(), "numpy": np.__version__,
                    "cpus": os.cpu_count(),
                    "omp_num_threads": os.environ.get("OMP_NUM_THREADS")},
        "stack": ["TipPosition(2 mm, gain 1)", "JointLimits(adaptive, hard)",
                  "Manipulability('vmi', weighted, adaptive, gain 2)"],
        "solvers": {name: {**{k: _stats(v) for k, v in rec.items()},
                           "failures": failures[name]} for name, rec in times.items()},
        "skipped": skipped,
        "warm_methods": methods,
    }


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.3f}"


def step_table(data: dict) -> str:
    """The table ``ctrqp bench step`` prints."""
    hdr = (f"{'solver':<24}{'step ms':>10}{'p10':>8}{'p90':>8}{'kinem. ms':>11}"
           f"{'solve ms':>10}{'backend ms':>12}{'fail':>6}")
    lines = [hdr, "-" * len(hdr)]
    for name, rec in data["solvers"].items():
        def med(key, rec=rec):
            return _fmt(rec[key]["median_ms"])
        lines.append(f"{name:<24}{med('step'):>10}{_fmt(rec['step']['p10_ms']):>8}"
                     f"{_fmt(rec['step']['p90_ms']):>8}{med('kinematics'):>11}"
                     f"{med('solve'):>10}{med('backend'):>12}{rec['failures']:>6}")
    for code, counts in data.get("warm_methods", {}).items():
        lines.append(f"warm solves ({code}): " + ", ".join(
            f"{method} {count}" for method, count in sorted(counts.items())))
    return "\n".join(lines)
