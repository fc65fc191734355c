"""``ctrqp map FILE.toml``: a batch map from a map spec (:mod:`ctrqp.batch.spec`)."""

from __future__ import annotations

from ctrqp.cli.common import (
    PLOT_FORMATS,
    UsageError,
    announce_compile,
    check_output,
    progress,
    say,
    warm_up,
)

__all__ = ["cmd_map"]


def _engine(args):
    """The engine of the command line: ``--scheduler`` (connected now, so that an
    unreachable address is a usage error before any work), ``--workers`` or the default."""
    if args.scheduler:
        from ctrqp.batch.dask_engine import DaskEngine
        from ctrqp.errors import SchedulerError

        try:
            return DaskEngine(address=args.scheduler)
        except SchedulerError as exc:
            raise UsageError(f"--scheduler {args.scheduler}: {exc}") from None
    return args.workers


def _report(args, run: dict) -> None:
    rate = run["rows"] / run["seconds"] if run["seconds"] > 0 else float("nan")
    say(args, f"{run['rows']} configurations in {run['seconds']:.2f} s ({rate:,.0f}/s) on "
              f"{run['engine']}, chunks of {run['chunk']}")
    say(args, "status: " + ", ".join(f"{k} {n}" for k, n in run["status"].items()))
    color = run["color"]
    line = f"workspace volume {run['workspace_volume_m3'] * 1e6:.4g} cm^3 (convex hull)"
    if f"mean_{color}" in run:
        line += (f"; {color}: mean {run[f'mean_{color}']:.4g}, min {run[f'min_{color}']:.4g}, "
                 f"max {run[f'max_{color}']:.4g}")
    say(args, line)


def cmd_map(args) -> int:
    """``ctrqp map``: evaluate the spec, write the arrays, the figure, the recording."""
    from ctrqp.batch.maps import run_map
    from ctrqp.batch.spec import load_map
    from ctrqp.errors import BatchInterrupted

    check_output(args.out, "--out", ("npz", "parquet"))
    check_output(args.plot, "--plot", PLOT_FORMATS)
    check_output(args.rrd, "--rrd", ("rrd",))
    spec = load_map(args.file)
    engine = _engine(args)
    if getattr(engine, "dashboard", None) and not progress(args):
        say(args, f"Dask dashboard at {engine.dashboard}")  # the bar's line says it otherwise
    announce_compile()
    warm_up()
    try:
        run = run_map(spec, out=args.out, plot=args.plot, rrd=args.rrd, engine=engine,
                      progress=progress(args))
    except BatchInterrupted as exc:
        where = f" in {args.out}" if args.out else ""
        say(args, f"interrupted: the finished chunks are kept{where}")
        raise KeyboardInterrupt from exc
    finally:
        if hasattr(engine, "close"):
            engine.close()
    _report(args, run)
    for flag, path in (("arrays", args.out), ("figure", args.plot), ("recording", args.rrd)):
        if path:
            say(args, f"wrote {flag} {path}")
    return 0
