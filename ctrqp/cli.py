"""The ``ctrqp`` command line: ``info``, ``run``, ``compare`` and ``bench``.

::

    ctrqp info [--alpha-deg A A A] [--gamma G G G] [--force FX FY FZ]
    ctrqp run FILE [--controller tsgp|rr|dls|qp[:backend]] [--rrd PATH] [--plot PATH]
                   [--json PATH] [--quiet]
    ctrqp compare FILE [--controllers rr,dls,...] [--json PATH] [--plot PATH] [--rrd PATH]
                       [--quiet]
    ctrqp bench fk|hessian|step [--samples N] [--seed S] [--json PATH] [--workers W]
                                [--subset K] [--quiet]

Exit status: 0 on success, 1 when a run stopped early (its partial results are still
printed and written), 2 for a bad command line or task file.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ctrqp.errors import ConfigurationError, CtrqpError, ScenarioError, SolverNotAvailable
from ctrqp.results import metrics_table, to_jsonable
from ctrqp.robot import PRESETS

__all__ = ["build_parser", "main"]


# =============================================================================== formatting
def _print(quiet: bool, *args, **kwargs) -> None:
    if not quiet:
        print(*args, **kwargs)


def _error(msg: str) -> None:
    print(f"ctrqp: error: {msg}", file=sys.stderr)


class _UsageError(Exception):
    """A bad command line found after parsing (exit status 2)."""


# =============================================================================== commands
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
            raise _UsageError(f"{flag} needs {n} values for the {robot.name} robot "
                              f"({n} tubes), got {len(values)}")
    return robot.q_from(np.deg2rad(alpha_deg), np.asarray(gamma, dtype=float), strict=True)


def _best_of(fn, repeat: int = 5) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _cmd_info(args) -> int:
    from ctrqp import manipulability as mp
    from ctrqp.robot import preset
    from ctrqp.version import __version__

    robot = preset(args.preset)
    q = _info_q(robot, args)
    wrench = np.r_[np.asarray(args.force, dtype=float), np.zeros(3)]
    shape = robot.solve(q, wrench)  # untimed: loads (or compiles) the numerical core
    neighbour = robot.solve(q + np.tile([0.01, -2e-4], robot.n), wrench)
    cold = _best_of(lambda: robot.solve(q, wrench))
    warm = _best_of(lambda: robot.solve(q, wrench, guess=neighbour))
    kin = robot.kinematics(q, wrench, guess=shape)
    if not args.quiet:
        print(f"ctrqp {__version__} -- {robot.name} robot, tube 1 innermost")
        print(_tube_table(robot))
        print()
    gamma = robot.exposed_lengths(q)
    print(f"solved shape: alpha = {np.round(np.rad2deg(q[0::2]), 3).tolist()} deg, gamma = "
          f"{np.round(gamma * 1e3, 3).tolist()} mm, tip force = {wrench[:3].tolist()} N")
    print(f"  q         = {np.round(q, 6).tolist()}  [alpha_1, beta_1, ...] (rad, m)")
    print(f"  tip       = {np.round(shape.tip_position * 1e3, 4).tolist()} mm, backbone "
          f"{shape.length * 1e3:.1f} mm in {len(shape.s)} samples")
    print(f"  tip axis  = {np.round(shape.rotations[-1][:, 2], 5).tolist()}")
    print(f"  solve     = {shape.method}, {shape.iterations} iterations, residual "
          f"{shape.residual:.2e}")
    print(f"  timing    = cold solve {cold * 1e3:.3f} ms, warm solve from a neighbour one "
          f"control step away {warm * 1e3:.3f} ms (best of 5 each, compiled core loaded)")
    print(f"  tip VMI   = {mp.vmi(kin.Jp).value:.5g} (of Jp), oriented compliance along -z = "
          f"{mp.oriented_cmi(kin.Cp[:, :3], [0, 0, -1]).value:.4g} m/N")
    return 0


def _load(path: str):
    from ctrqp.scenario import load_scenario

    return load_scenario(path)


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
        _print(args.quiet, f"wrote {path}")
    if args.plot:
        fig = plot_comparison(results, obstacles=scn.obstacles,
                              title=f"{scn.name}: {scn.description}" if scn.description
                              else None)
        _print(args.quiet, f"wrote {save_figure(fig, args.plot)}")
    if args.rrd:
        _print(args.quiet, f"wrote {record(results, args.rrd, obstacles=scn.obstacles)}")


def _header(scn) -> str:
    return (f"{scn.name} ({scn.source}): {len(scn.trajectory)} steps of dt = {scn.dt} s, "
            f"tip force {scn.wrench[:3].tolist()} N, {len(scn.obstacles)} obstacle(s); index "
            f"{scn.index} ({scn.index_sense})")


def _cmd_run(args) -> int:
    scn = _load(args.file)
    try:
        controller = scn.controller(args.controller)
    except SolverNotAvailable as exc:
        raise _UsageError(f"--controller: {exc}") from None
    _print(args.quiet, _header(scn))
    result = scn.run(controller, progress=not args.quiet, raise_on_failure=False)
    results = {controller.name: result}
    _print(args.quiet, metrics_table({controller.name: result.metrics()}))
    _write_outputs(args, scn, results, compare=False)
    if not result.completed:
        _error(result.error or "the run stopped early")
        return 1
    return 0


def _cmd_compare(args) -> int:
    scn = _load(args.file)
    names = None
    if args.controllers:
        names = [c.strip() for c in args.controllers.split(",") if c.strip()]
    _print(args.quiet, _header(scn))
    results = scn.compare(names, progress=not args.quiet)
    _print(args.quiet, metrics_table({k: r.metrics() for k, r in results.items()}))
    _write_outputs(args, scn, results, compare=True)
    failed = [r for r in results.values() if not r.completed]
    for r in failed:
        _error(r.error or f"{r.controller} stopped early")
    return 1 if failed else 0


def _bench_scenarios(args, kwargs: dict) -> int:
    from ctrqp.bench.scenarios import bench_scenarios, table

    if args.workers is not None:
        kwargs["workers"] = args.workers
    data = bench_scenarios(tier=args.tier, quiet=args.quiet, **kwargs)
    _print(args.quiet, table(data))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(to_jsonable(data), indent=1))
        _print(args.quiet, f"wrote {args.json}")
    return 0


def _bench_qp(args, kwargs: dict) -> int:
    from ctrqp.bench import qp

    data = qp.bench_qp(quiet=args.quiet, **kwargs)
    data["levels"] = qp.bench_levels(**kwargs)
    _print(args.quiet, qp.table(data))
    _print(args.quiet, f"solver call with soft rows / priorities ({data['levels']['backend']}, "
                       "same configurations, median ms): " + ", ".join(
                           f"{k} {v:.3f}" for k, v in data["levels"]["median_ms"].items()))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(to_jsonable(data), indent=1))
        _print(args.quiet, f"wrote {args.json}")
    return 0


def _bench_endurance(args) -> int:
    from ctrqp.bench.endurance import bench_endurance, table

    data = bench_endurance(loops=args.loops, quiet=args.quiet)
    _print(args.quiet, table(data))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(to_jsonable(data), indent=1))
        _print(args.quiet, f"wrote {args.json}")
    return 0


def _cmd_bench(args) -> int:
    kwargs = {}
    if args.samples is not None:
        kwargs["samples"] = args.samples
    if args.seed is not None:
        kwargs["seed"] = args.seed
    if args.subset is not None and args.what != "hessian":
        raise SystemExit("ctrqp bench: --subset applies to 'hessian' only")
    if args.workers is not None and args.what == "step":
        raise SystemExit("ctrqp bench: --workers applies to 'fk', 'hessian' and 'scenarios'")
    if args.what == "scenarios":
        return _bench_scenarios(args, kwargs)
    if args.what == "endurance":
        return _bench_endurance(args)
    if args.what == "qp":
        return _bench_qp(args, kwargs)
    if args.what in ("fk", "hessian"):
        from ctrqp import bench

        if args.workers is not None:
            kwargs["workers"] = args.workers
        if args.subset is not None:
            kwargs["subset"] = args.subset
        fn = bench.fk if args.what == "fk" else bench.hessian
        fn(json_path=args.json, quiet=args.quiet, **kwargs)
        return 0
    from ctrqp.bench.step import bench_step, step_table

    bar = None
    progress = None
    if not args.quiet:
        from tqdm.auto import tqdm

        bar = tqdm(total=kwargs.get("samples", 100), desc="bench step", unit="sample",
                   leave=False)

        def progress(done, total):
            bar.total = total
            bar.n = done
            bar.refresh()
    try:
        data = bench_step(progress=progress, **kwargs)
    finally:
        if bar is not None:
            bar.close()
    _print(args.quiet, f"one control step (scenario-1 stack), {data['samples']} samples, seed "
                       f"{data['seed']}, median / p10 / p90 over samples:")
    _print(args.quiet, step_table(data))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(data, indent=1))
        _print(args.quiet, f"wrote {args.json}")
    return 0


# =============================================================================== parser
def _int_at_least(minimum: int):
    """argparse type: an integer >= ``minimum``."""

    what = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    return parse


_positive_int = _int_at_least(1)
_non_negative_int = _int_at_least(0)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of :func:`main`."""
    p = argparse.ArgumentParser(
        prog="ctrqp", description="Concentric tube robots: mechanics, Hessians, manipulability-"
                                  "based redundancy resolution (TSGP, RR, DLS, QP).")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    info = sub.add_parser("info", help="a preset robot's tubes and one solved shape")
    info.add_argument("--preset", choices=tuple(PRESETS), default="paper",
                      help="the robot (default: the paper's three tubes)")
    info.add_argument("--alpha-deg", nargs="+", type=float, default=None, metavar="A",
                      help="base rotations, one per tube (degrees; default 0 each)")
    info.add_argument("--gamma", nargs="+", type=float, default=None, metavar="G",
                      help="exposed lengths, one per tube (m; default 0.06 each)")
    info.add_argument("--force", nargs=3, type=float, default=[0.0, 0.0, 0.0],
                      metavar=("FX", "FY", "FZ"), help="tip force (N, world frame)")
    info.add_argument("--quiet", action="store_true", help="only the solved shape")
    info.set_defaults(func=_cmd_info)

    def outputs(sp, what: str):
        sp.add_argument("file", help="task file (TOML), e.g. tasks/square.toml")
        sp.add_argument("--rrd", metavar="PATH", help="write a rerun recording")
        sp.add_argument("--plot", metavar="PATH", help="write a figure (png, pdf, svg)")
        sp.add_argument("--json", metavar="PATH", help=what)
        sp.add_argument("--quiet", action="store_true", help="no progress bars, no table")

    run = sub.add_parser("run", help="simulate one controller on a task file")
    outputs(run, "write the recorded run (arrays and metrics) as JSON")
    run.add_argument("--controller", default=None,
                     help="a controller the file lists (by name), or tsgp, rr, dls, qp, "
                          "qp:<backend> (default: the file's TSGP)")
    run.set_defaults(func=_cmd_run)

    cmp_ = sub.add_parser("compare", help="run every controller of a task file and compare")
    outputs(cmp_, "write {controller: metrics} as JSON")
    cmp_.add_argument("--controllers", metavar="LIST", default=None,
                      help="comma-separated subset/extra controllers (default: the file's)")
    cmp_.set_defaults(func=_cmd_compare)

    bench = sub.add_parser("bench", help="benchmarks (timings, not tests)")
    bench.add_argument("what", choices=("fk", "hessian", "step", "scenarios", "endurance",
                                        "qp"))
    bench.add_argument("--samples", type=_positive_int, default=None)
    bench.add_argument("--seed", type=int, default=None)
    bench.add_argument("--json", metavar="PATH", default=None)
    bench.add_argument("--workers", type=_positive_int, default=None,
                       help="processes (fk: 1, hessian: 2 by default)")
    bench.add_argument("--subset", type=_non_negative_int, default=None,
                       help="hessian: configurations that also run every Table 3 column "
                            "(0: none)")
    bench.add_argument("--tier", choices=("mild", "broad"), default="mild",
                       help="scenarios: how far the cases stray from the shipped files")
    bench.add_argument("--loops", type=_positive_int, default=100,
                       help="endurance: how many times the square is repeated")
    bench.add_argument("--quiet", action="store_true")
    bench.set_defaults(func=_cmd_bench)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ctrqp`` console script; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ScenarioError, _UsageError) as exc:
        _error(str(exc))
        return 2
    except ConfigurationError as exc:
        _error(str(exc))
        return 2
    except CtrqpError as exc:
        _error(f"{type(exc).__name__}: {exc}")
        return 1
    except KeyboardInterrupt:  # pragma: no cover - interactive
        _error("interrupted")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
