"""The ``ctrqp bench ...`` commands: each runs one benchmark of :mod:`ctrqp.bench` and
prints its table (the benchmark's own defaults unless a flag is given)."""

from __future__ import annotations

import json
from pathlib import Path

from ctrqp.cli.common import announce_compile, check_output, progress, say, warm_up
from ctrqp.results import to_jsonable

__all__ = [
    "bench_endurance",
    "bench_fk",
    "bench_flops",
    "bench_fuzz",
    "bench_hessian",
    "bench_map",
    "bench_qp",
    "bench_scenarios",
    "bench_stability",
    "bench_step",
]


def _given(args, *names: str) -> dict:
    """The flags among ``names`` that were given (switches: only when set), as keyword
    arguments."""
    given = {n: getattr(args, n, None) for n in names}
    return {n: v for n, v in given.items() if v is not None and v is not False}  # 0 is given


def _start(args) -> None:
    check_output(args.json, "--json", ("json",))
    announce_compile()
    warm_up()


def _write_json(args, data: dict) -> None:
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(to_jsonable(data), indent=1))
        say(args, f"wrote {path}")


def _mechanics(args, fn, *flags: str) -> int:
    _start(args)
    fn(json_path=args.json, quiet=args.quiet, **_given(args, "samples", "seed", *flags))
    return 0


def bench_fk(args) -> int:
    """``ctrqp bench fk``: :func:`ctrqp.bench.fk`."""
    from ctrqp import bench

    return _mechanics(args, bench.fk, "workers", "legacy", "baseline", "preset")


def bench_hessian(args) -> int:
    """``ctrqp bench hessian``: :func:`ctrqp.bench.hessian`."""
    from ctrqp import bench

    return _mechanics(args, bench.hessian, "workers", "subset", "legacy", "baseline",
                      "preset")


def bench_flops(args) -> int:
    """``ctrqp bench flops``: :func:`ctrqp.bench.flops.bench_flops`."""
    from ctrqp.bench import flops

    return _mechanics(args, flops.bench_flops, "preset")


def bench_accuracy(args) -> int:
    """``ctrqp bench accuracy``: :func:`ctrqp.bench.accuracy.accuracy`."""
    from ctrqp.bench import accuracy

    return _mechanics(args, accuracy.accuracy, "workers", "baseline", "preset")


def bench_stability(args) -> int:
    """``ctrqp bench stability``: :func:`ctrqp.bench.stability.bench_stability`."""
    from ctrqp.bench import stability

    return _mechanics(args, stability.bench_stability, "workers", "preset")


def bench_fuzz(args) -> int:
    """``ctrqp bench fuzz``: :func:`ctrqp.bench.stability.fuzz_cold_solves`."""
    from ctrqp.bench import stability

    return _mechanics(args, stability.fuzz_cold_solves, "workers", "starts")


def bench_step(args) -> int:
    """``ctrqp bench step``: :func:`ctrqp.bench.step.bench_step` with a progress bar."""
    from ctrqp.bench.step import bench_step as run
    from ctrqp.bench.step import step_table

    _start(args)
    kwargs = _given(args, "samples", "seed", "legacy", "baseline", "preset")
    bar = None
    if progress(args):
        from tqdm.auto import tqdm

        bar = tqdm(total=kwargs.get("samples", 100), desc="bench step", unit="sample",
                   leave=False)

    def advance(done: int, total: int) -> None:
        if bar is not None:
            bar.total, bar.n = total, done
            bar.refresh()

    try:
        data = run(progress=advance, **kwargs)
    finally:
        if bar is not None:
            bar.close()
    say(args, f"one control step (scenario-1 stack, {data['preset']} robot), "
              f"{data['samples']} samples, seed {data['seed']}, median / p10 / p90 over "
              "samples:")
    say(args, step_table(data))
    _write_json(args, data)
    return 0


def bench_scenarios(args) -> int:
    """``ctrqp bench scenarios``: :func:`ctrqp.bench.scenarios.bench_scenarios`."""
    from ctrqp.bench.scenarios import bench_scenarios as run
    from ctrqp.bench.scenarios import table

    _start(args)
    data = run(tier=args.tier, quiet=not progress(args),
               **_given(args, "samples", "seed", "workers"))
    say(args, table(data))
    _write_json(args, data)
    return 0


def bench_endurance(args) -> int:
    """``ctrqp bench endurance``: :func:`ctrqp.bench.endurance.bench_endurance`."""
    from ctrqp.bench.endurance import bench_endurance as run
    from ctrqp.bench.endurance import table

    _start(args)
    data = run(loops=args.loops, quiet=not progress(args))
    say(args, table(data))
    _write_json(args, data)
    return 0


def bench_qp(args) -> int:
    """``ctrqp bench qp``: :func:`ctrqp.bench.qp.bench_qp` and
    :func:`ctrqp.bench.qp.bench_levels` on the same seed."""
    from ctrqp.bench import qp

    _start(args)
    kwargs = _given(args, "samples", "seed")
    data = qp.bench_qp(quiet=not progress(args), **kwargs)
    data["levels"] = qp.bench_levels(**kwargs)
    say(args, qp.table(data))
    say(args, f"solver call with soft rows / priorities ({data['levels']['backend']}, "
              "same configurations, median ms): " + ", ".join(
                  f"{k} {v:.3f}" for k, v in data["levels"]["median_ms"].items()))
    _write_json(args, data)
    return 0


def bench_map(args) -> int:
    """``ctrqp bench map``: :func:`ctrqp.bench.maps.bench_map` (batch maps, issue 13)."""
    from ctrqp.bench.maps import bench_map as run
    from ctrqp.bench.maps import table

    _start(args)
    parts = tuple(args.parts.split(",")) if args.parts else None
    data = run(parts=parts, quiet=not progress(args),
               **_given(args, "samples", "seed", "workers", "hessian_samples", "memory",
                        "baseline"))
    say(args, table(data))
    _write_json(args, data)
    return 0
