"""Running a map spec end to end (``ctrqp map``): evaluate its rows chunk by chunk into the
output file, then read back what the figure and the recording need (the tips, the colouring
index and the status) and summarise it."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from ctrqp.batch.figure import plot_map
from ctrqp.batch.quantities import QUANTITIES
from ctrqp.batch.recording import record_map
from ctrqp.batch.runner import Progress, stream
from ctrqp.batch.sinks import read_output
from ctrqp.batch.spec import MapSpec
from ctrqp.batch.summary import summarize

__all__ = ["run_map"]


def run_map(spec: MapSpec, *, out: str | Path | None = None, plot: str | Path | None = None,
            rrd: str | Path | None = None, engine=None, progress: Progress = True
            ) -> dict[str, Any]:
    """Evaluate ``spec`` into ``out`` (``.npz`` / ``.parquet``; a temporary ``.npz`` when
    ``None``), write the figure ``plot`` and the recording ``rrd`` when given. Returns the
    run's summary (:func:`~ctrqp.batch.runner.stream`) with the map's figures of merit
    (:func:`~ctrqp.batch.summary.summarize`)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(out) if out is not None else Path(tmp) / f"{spec.name}.npz"
        run = stream(spec.robot, spec.rows, path, quantities=spec.quantities, engine=engine,
                     chunk=spec.chunk, progress=progress, directions=spec.directions,
                     start=spec.start, meta={"map": spec.name, "source": spec.source,
                                             "color": spec.color})
        wanted = ["tip", "status"] + ([spec.color] if spec.color != "tip" else [])
        arrays, _ = read_output(path, wanted)
    merit = summarize(arrays, spec.color)
    run.update(merit)
    run["path"] = str(out) if out is not None else None
    if plot is not None:
        from ctrqp.plotting import save_figure

        unit = QUANTITIES[spec.color].unit if spec.color != "tip" else "mm"
        save_figure(plot_map(arrays, spec.color, unit=unit, title=spec.name), plot)
    if rrd is not None:
        record_map(arrays, rrd, spec.color, name=spec.name,
                   summary={k: v for k, v in merit.items()})
    return run
