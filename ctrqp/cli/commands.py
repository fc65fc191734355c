"""The commands ``info``, ``run`` and ``compare``."""

from __future__ import annotations

import json
import math
import time
import warnings
from pathlib import Path

import numpy as np

from ctrqp.cli.common import (
    PLOT_FORMATS,
    UsageError,
    announce_compile,
    check_output,
    error,
    progress,
    say,
    warm_up,
)
from ctrqp.errors import CtrqpError, UnstableEquilibriumWarning
from ctrqp.results import metrics_table, to_jsonable

__all__ = ["cmd_compare", "cmd_info", "cmd_run"]


def _tube_table(robot) -> str:
    hdr = (f"{'tube':<5}{'ID mm':>8}{'OD mm':>8}{'straight mm':>13}{'curved mm':>11}"
           f"{'kappa 1/m':>11}{'E GPa':>8}{'G GPa':>8}{'gamma mm':>14}")
    lines = [hdr, "-" * len(hdr)]
    for i, t in enumerate(robot.tubes, start=1):
        lines.append(f"{i:<5}{t.inner_diameter * 1e3:>8.3f}{t.outer_diameter * 1e3:>8.3f}"
                     f"{t.straight_length * 1e3:>13.0f}{t.curved_length * 1e3:>11.0f}"
                     f"{t.curvature:>11.1f}{t.youngs_modulus / 1e9:>8.1f}"
                     f"{t.shear_modulus / 1e9:>8.1f}"
                     f"{f'{t.gamma_min * 1e3:.0f}..{t.gamma_max * 1e3:.0f}':>14}")
    return "\n".join(lines)


def _info_q(robot, args) -> np.ndarray:
    """The joints of ``info``'s configuration (defaults: zero rotations, 60 mm exposed)."""
    n = robot.n
    alpha_deg = args.alpha_deg if args.alpha_deg is not None else [0.0] * n
    gamma = args.gamma if args.gamma is not None else [0.06] * n
    for flag, values in (("--alpha-deg", alpha_deg), ("--gamma", gamma)):
        if len(values) != n:
            raise UsageError(f"{flag} needs {n} values for the {robot.name} robot "
                              f"({n} tubes), got {len(values)}")
    return robot.q_from(np.deg2rad(alpha_deg), np.asarray(gamma, dtype=float), strict=True)


def _best_of(fn, repeat: int = 5) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def cmd_info(args) -> int:
    from ctrqp import manipulability as mp
    from ctrqp.mechanics.stability import elastic_stability
    from ctrqp.robot import preset
    from ctrqp.version import __version__

    robot = preset(args.preset)
    q = _info_q(robot, args)
    announce_compile()
    wrench = np.r_[np.asarray(args.force, dtype=float), np.zeros(3)]
    shape = robot.solve(q, wrench)  # untimed: loads (or compiles) the numerical core
    with warnings.catch_warnings():  # warned once, above
        warnings.simplefilter("ignore", UnstableEquilibriumWarning)
        neighbour = robot.solve(q + np.tile([0.01, -2e-4], robot.n), wrench)
        cold = _best_of(lambda: robot.solve(q, wrench, check_stability=False))
        warm = _best_of(lambda: robot.solve(q, wrench, guess=neighbour, check_stability=False))
        test_time = _best_of(lambda: elastic_stability(shape))
        kin = robot.kinematics(q, wrench, guess=shape)
    say(args, f"ctrqp {__version__} -- {robot.name} robot, tube 1 innermost")
    say(args, _tube_table(robot))
    say(args)
    gamma = robot.exposed_lengths(q)
    print(f"solved shape: alpha = {np.round(np.rad2deg(q[0::2]), 3).tolist()} deg, gamma = "
          f"{np.round(gamma * 1e3, 3).tolist()} mm, tip force = {wrench[:3].tolist()} N")
    print(f"  q         = {np.round(q, 6).tolist()}  [alpha_1, beta_1, ...] (rad, m)")
    print(f"  tip       = {np.round(shape.tip_position * 1e3, 4).tolist()} mm, backbone "
          f"{shape.length * 1e3:.1f} mm in {len(shape.s)} samples")
    print(f"  tip axis  = {np.round(shape.rotations[-1][:, 2], 5).tolist()}")
    print(f"  solve     = {shape.method}, {shape.iterations} iterations, residual "
          f"{shape.residual:.2e}")
    test = shape.jacobi_test
    print(f"  stability = {test.value:.4g} ({'stable' if test.stable else 'UNSTABLE'}: "
          f"{test.index} negative eigenvalue(s) of the second variation; 1 = straight, "
          "untwisted tubes, 0 = a bifurcation)")
    print(f"  timing    = cold solve {cold * 1e3:.3f} ms, warm solve from a neighbour one "
          f"control step away {warm * 1e3:.3f} ms, stability test {test_time * 1e3:.3f} ms "
          "(best of 5 each, compiled core loaded)")
    print(f"  tip VMI   = {mp.vmi(kin.Jp).value:.5g} (of Jp), oriented compliance along -z = "
          f"{mp.oriented_cmi(kin.Cp[:, :3], [0, 0, -1]).value:.4g} m/N")
    return 0


def _check_outputs(args) -> None:
    check_output(args.plot, "--plot", PLOT_FORMATS)
    check_output(args.rrd, "--rrd", ("rrd",))
    check_output(args.json, "--json", ("json",))


def _bench_case(spec: str):
    """The scenario of ``--case SCENARIO:TIER:SEED:N`` (:func:`ctrqp.bench.cases.case`)."""
    from ctrqp.bench.cases import case

    try:
        return case(spec)
    except ValueError as exc:
        raise UsageError(f"--case: {exc}") from None


def _load(args):
    from ctrqp.scenario import load_scenario

    if (args.file is None) == (args.case is None):
        raise UsageError("give a task file or --case SCENARIO:TIER:SEED:N (one of them)")
    _check_outputs(args)
    announce_compile()  # reading the file solves shapes (reach, starts inside obstacles)
    return _bench_case(args.case) if args.case else load_scenario(args.file)


def _write_outputs(args, scn, results: dict, *, compare: bool) -> None:
    from ctrqp.logging import record
    from ctrqp.plotting import plot_comparison, save_figure

    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        if compare:
            data = {name: r.metrics() for name, r in results.items()}
            path.write_text(json.dumps(to_jsonable(data), indent=1))
        else:
            (result,) = results.values()
            result.save_json(path)
        say(args, f"wrote {path}")
    if args.plot:
        fig = plot_comparison(results, obstacles=scn.obstacles,
                              title=f"{scn.name}: {scn.description}" if scn.description
                              else None)
        say(args, f"wrote {save_figure(fig, args.plot)}")
    if args.rrd:
        say(args, f"wrote {record(results, args.rrd, obstacles=scn.obstacles)}")


def _header(scn) -> str:
    return (f"{scn.name} ({scn.source}): {len(scn.trajectory)} steps of dt = {scn.dt} s, "
            f"tip force {scn.wrench[:3].tolist()} N, {len(scn.obstacles)} obstacle(s); index "
            f"{scn.index} ({scn.index_sense})")


def _controller(scn, name: str | None, flag: str):
    """The controller ``name`` of the command line, built once to check it (the file's own
    controllers were checked when it was read)."""
    try:
        spec = scn.controller(name)
        spec.make()
    except (CtrqpError, TypeError, ValueError) as exc:
        raise UsageError(f"{flag}: cannot use {name!r}: {exc}") from None
    return spec


def cmd_run(args) -> int:
    scn = _load(args)
    controller = _controller(scn, args.controller, "--controller")
    warm_up(scn, [controller.name])
    say(args, _header(scn))
    result = scn.run(controller, progress=progress(args), raise_on_failure=False)
    say(args, metrics_table({controller.name: result.metrics()}))
    _write_outputs(args, scn, {controller.name: result}, compare=False)
    if not result.completed:
        error(result.error or "the run stopped early")
        return 1
    return 0


def cmd_compare(args) -> int:
    scn = _load(args)
    names = None
    if args.controllers:
        names = [c.strip() for c in args.controllers.split(",") if c.strip()]
        for name in names:
            _controller(scn, name, "--controllers")
    warm_up(scn, names)
    say(args, _header(scn))
    results = scn.compare(names, progress=progress(args))
    say(args, metrics_table({k: r.metrics() for k, r in results.items()}))
    _write_outputs(args, scn, results, compare=True)
    failed = [r for r in results.values() if not r.completed]
    for r in failed:
        error(r.error or f"{r.controller} stopped early")
    return 1 if failed else 0
