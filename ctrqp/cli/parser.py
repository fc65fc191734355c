"""The argument parser: every flag with help text, every parse error on one line."""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn

from ctrqp.cli import benchmarks, commands, maps
from ctrqp.robot import PRESETS
from ctrqp.version import __version__

__all__ = ["build_parser"]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``ctrqp: error: ...`` and exit status 2."""

    def error(self, message: str) -> NoReturn:
        where = self.prog.removeprefix("ctrqp").strip()
        prefix = f"{where}: " if where else ""
        print(f"ctrqp: error: {prefix}{' '.join(message.split())} (see {self.prog} --help)",
              file=sys.stderr)
        raise SystemExit(2)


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

    parse.__name__ = what  # argparse names the type in its messages
    return parse


POSITIVE = _int_at_least(1)
NON_NEGATIVE = _int_at_least(0)


def _common(sp: argparse.ArgumentParser) -> None:
    """``--quiet`` and ``--progress``, on every command."""
    sp.add_argument("--quiet", action="store_true",
                    help="print nothing but errors (and info's solved shape)")
    sp.add_argument("--progress", action="store_true",
                    help="show progress bars even when stderr is not a terminal")


def _info(sub) -> None:
    info = sub.add_parser("info", help="a preset robot's tubes and one solved shape",
                          description="A preset robot's tubes and one solved shape, with the "
                                      "time of a cold and of a warm-started solve.")
    info.add_argument("--preset", choices=tuple(PRESETS), default="paper",
                      help="the robot (default: the paper's three tubes)")
    info.add_argument("--alpha-deg", nargs="+", type=float, default=None, metavar="A",
                      help="base rotations, one per tube (degrees; default 0 each)")
    info.add_argument("--gamma", nargs="+", type=float, default=None, metavar="G",
                      help="exposed lengths, one per tube, innermost first (m; default "
                           "0.06 each)")
    info.add_argument("--force", nargs=3, type=float, default=[0.0, 0.0, 0.0],
                      metavar=("FX", "FY", "FZ"), help="tip force (N, world frame; "
                                                       "default 0 0 0)")
    _common(info)
    info.set_defaults(func=commands.cmd_info)


def _outputs(sp, json_help: str) -> None:
    sp.add_argument("file", nargs="?", default=None,
                    help="task file (TOML), e.g. tasks/square.toml")
    sp.add_argument("--case", metavar="SCENARIO:TIER:SEED:N", default=None,
                    help="instead of a file, case N of `ctrqp bench scenarios` (e.g. "
                         "obstacle:mild:1:7, as its table lists the cases TSGP misses)")
    sp.add_argument("--rrd", metavar="PATH", help="write a rerun recording (.rrd)")
    sp.add_argument("--plot", metavar="PATH", help="write a figure (.png, .pdf, .svg, ...)")
    sp.add_argument("--json", metavar="PATH", help=json_help)
    _common(sp)


def _simulations(sub) -> None:
    run = sub.add_parser("run", help="simulate one controller on a task file",
                         description="Simulate one controller on a task file (or a case "
                                     "of `ctrqp bench scenarios`, --case); print its "
                                     "metrics, optionally write JSON, a figure, a recording.")
    _outputs(run, "write the recorded run (arrays and metrics) as JSON")
    run.add_argument("--controller", default=None, metavar="NAME",
                     help="a controller the file lists (by name), or tsgp, rr, dls, qp, "
                          "qp:<backend> (default: the file's TSGP)")
    run.set_defaults(func=commands.cmd_run)

    cmp_ = sub.add_parser("compare", help="run every controller of a task file and compare",
                          description="Run the controllers of a task file (or of a case "
                                      "of `ctrqp bench scenarios`, --case) on the same "
                                      "trajectory and print one table.")
    _outputs(cmp_, "write {controller: metrics} as JSON")
    cmp_.add_argument("--controllers", metavar="LIST", default=None,
                      help="comma-separated controllers (names the file lists, or tsgp, rr, "
                           "dls, qp, qp:<backend>; default: all the file lists)")
    cmp_.set_defaults(func=commands.cmd_compare)


def _sampled(sp, samples: int, what: str) -> None:
    sp.add_argument("--samples", type=POSITIVE, default=None, metavar="N",
                    help=f"{what} (default {samples})")
    sp.add_argument("--seed", type=int, default=None, metavar="S",
                    help="seed of the random set (default 0)")


def _bench_json(sp) -> None:
    sp.add_argument("--json", metavar="PATH", default=None,
                    help="also write the full result as JSON")
    _common(sp)


def _benchmark(kinds, name: str, help_text: str, func, *, samples: int | None = None,
               what: str = "random configurations", workers: str | None = None):
    """One ``ctrqp bench NAME`` parser: ``--samples``/``--seed`` (when ``samples`` is its
    default count), ``--workers`` (when ``workers`` says its default), ``--json``, the
    common flags; returned for its own flags."""
    sp = kinds.add_parser(name, help=help_text)
    if samples is not None:
        _sampled(sp, samples, what)
    if workers is not None:
        sp.add_argument("--workers", type=POSITIVE, default=None, metavar="W",
                        help=f"processes (default {workers})")
    _bench_json(sp)
    sp.set_defaults(func=func)
    return sp


def _bench(sub) -> None:
    bench = sub.add_parser("bench", help="benchmarks (timings and success fractions, not "
                                         "tests)",
                           description="Benchmarks: timings side by side with a baseline in "
                                       "one run, success fractions of randomised cases.")
    kinds = bench.add_subparsers(dest="what", required=True, metavar="BENCHMARK",
                                 parser_class=_Parser)
    _bench_mechanics(kinds)
    _bench_control(kinds)
    _bench_batch(kinds)


ALONE = "1: timings without contention"


def _bench_mechanics(kinds) -> None:
    """The benchmarks of the mechanics: fk, hessian, step, accuracy, stability, flops, fuzz."""
    fk = _benchmark(kinds, "fk", "shape solves: cold, warm-started, with J and C",
                    benchmarks.bench_fk, samples=100, workers=ALONE)
    hs = _benchmark(kinds, "hessian", "the paper's Table 3: J, C, dJ, dC by derivative "
                    "propagation vs finite differences", benchmarks.bench_hessian,
                    samples=1000, workers="2")
    hs.add_argument("--subset", type=NON_NEGATIVE, default=None, metavar="K",
                    help="configurations that also run every Table 3 column and the error "
                         "against the reference (default 50; 0: none)")
    st = _benchmark(kinds, "step", "one control step per solver (TSGP, each QP backend)",
                    benchmarks.bench_step, samples=100)
    ac = _benchmark(kinds, "accuracy", "errors of tip, J, C, dJ, dC against SciPy DOP853 "
                    "per step bound (the README's table)", benchmarks.bench_accuracy,
                    samples=30, what="honest configurations", workers="2")
    for sp in (fk, hs, st):
        sp.add_argument("--legacy", action="store_true",
                        help="the first release's configuration sets instead of the honest "
                             "ones (torsion in >= 3/4, loaded halves, realistic warm starts)")
    for sp in (fk, hs, st, ac):
        sp.add_argument("--baseline", metavar="MODULE", default=None,
                        help="an importable copy of an earlier ctrqp (e.g. ctrqp_base), timed "
                             "side by side on the same configurations")
    sb = _benchmark(kinds, "stability", "cost of the elastic stability measure and its "
                    "gradient against the Hessian set", benchmarks.bench_stability,
                    samples=100, what="random configurations (half loaded)", workers=ALONE)
    fl = _benchmark(kinds, "flops", "flop counts and GFlop/s of each kernel pass of the "
                    "Hessian set (counted by a Python replay, ~5 s a configuration)",
                    benchmarks.bench_flops, samples=10, what="honest configurations")
    for sp in (fk, hs, st, ac, sb, fl):
        sp.add_argument("--preset", choices=tuple(PRESETS), default=None,
                        help="the robot (default: the paper's three tubes)")
    fz = _benchmark(kinds, "fuzz", "cold solves of random loaded configurations: failures "
                    "with and without the fallback stages", benchmarks.bench_fuzz,
                    samples=2400, what="random loaded configurations", workers="1")
    fz.add_argument("--starts", type=POSITIVE, default=None, metavar="K",
                    help="random Newton starts of the reference search (default 300)")


def _bench_control(kinds) -> None:
    """The benchmarks of the controllers: scenarios, endurance, qp."""
    sc = _benchmark(kinds, "scenarios", "randomised cases of the shipped task files: "
                    "fractions that reach their goals", benchmarks.bench_scenarios,
                    samples=40, what="cases per scenario", workers="2")
    sc.add_argument("--tier", choices=("mild", "broad"), default="mild",
                    help="how far the cases stray from the shipped files (default mild)")
    en = _benchmark(kinds, "endurance", "the square repeated in one run: drift, joints, "
                    "step time, memory", benchmarks.bench_endurance)
    en.add_argument("--loops", type=POSITIVE, default=100, metavar="N",
                    help="how many times the square is repeated (default 100)")
    _benchmark(kinds, "qp", "QP backends on hard problems: failures, agreement, time; cost "
               "of soft rows and priority levels", benchmarks.bench_qp, samples=200,
               what="random problems")


def _bench_batch(kinds) -> None:
    """The benchmark of batch maps."""
    flags = {
        "--hessian-samples": dict(type=POSITIVE, metavar="N",
                                  help="configurations of the Hessian-set case (default 2000; "
                                       "the paper's benchmark has 10000)"),
        "--parts": dict(metavar="LIST", help="comma-separated cases: tip, jvmi, hessian, "
                                             "scaling, dask, warm, rows, memory (default all "
                                             "but warm, rows and memory)"),
        "--baseline": dict(metavar="MODULE", help="an importable copy of an earlier ctrqp "
                                                  "(e.g. ctrqp_base) timed by the warm and "
                                                  "rows cases on the same rows"),
        "--memory": dict(type=POSITIVE, nargs="+", metavar="N",
                         help="row counts of the memory case: peak memory of a tip-only map "
                              "streamed to .npz (default 20000 100000)"),
    }
    bm = _benchmark(kinds, "map", "batch maps: configurations/s tip-only, with J and VMI, the "
                    "Hessian set; 1 vs 2 workers; local vs Dask; memory", benchmarks.bench_map,
                    samples=4000, workers="1 and every core")
    for flag, options in flags.items():
        bm.add_argument(flag, default=None, **options)


def _map(sub) -> None:
    mp = sub.add_parser("map", help="a batch map from a map spec (TOML): arrays, figure, "
                                    "recording",
                        description="Evaluate the configurations of a map spec (grid or random "
                                    "samples) on local processes or a Dask cluster; write the "
                                    "arrays, a figure and a rerun recording of the workspace.")
    mp.add_argument("file", help="map spec (TOML), e.g. tasks/workspace.toml")
    mp.add_argument("--out", metavar="PATH", help="write the arrays (.npz or .parquet), "
                                                  "streamed chunk by chunk")
    mp.add_argument("--plot", metavar="PATH", help="write the figure (.png, .pdf, .svg, ...)")
    mp.add_argument("--rrd", metavar="PATH", help="write a rerun recording of the point cloud")
    mp.add_argument("--scheduler", metavar="ADDRESS", default=None,
                    help="a Dask scheduler to run on (tcp://host:8786; default: local "
                         "processes)")
    mp.add_argument("--workers", type=POSITIVE, default=None, metavar="W",
                    help="local worker processes (default: every core)")
    _common(mp)
    mp.set_defaults(func=maps.cmd_map)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of :func:`ctrqp.cli.main`."""
    p = _Parser(prog="ctrqp",
                description="Concentric tube robots: mechanics, Hessians, manipulability-based "
                            "redundancy resolution (TSGP, RR, DLS, QP).")
    p.add_argument("--version", action="version", version=f"ctrqp {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND",
                           parser_class=_Parser)
    _info(sub)
    _simulations(sub)
    _map(sub)
    _bench(sub)
    return p
