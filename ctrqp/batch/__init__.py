"""Batch maps: quantities of many configurations at once, on local processes or a Dask
cluster (issue 13).

::

    import ctrqp, ctrqp.batch
    robot = ctrqp.paper_robot()
    qs = [robot.random_q(rng) for _ in range(10_000)]
    out = ctrqp.batch.evaluate(robot, qs, quantities=("tip", "vmi"))
    out["tip"], out["vmi"], out["status"]        # (N, 3), (N,), (N,) int8

* :func:`evaluate` returns arrays in input row order; :func:`stream` writes them to an
  ``.npz`` / ``.parquet`` file chunk by chunk (flat memory);
* quantities: :data:`QUANTITIES` (:mod:`ctrqp.batch.quantities`); every row has a
  ``status`` (:mod:`ctrqp.batch.status`): failed rows are marked, never dropped;
* rows: an array, a :class:`Grid` or seeded :class:`Samples` (:mod:`ctrqp.batch.inputs`),
  cut into fixed segments ordered for warm starts;
* engines (:func:`resolve_engine`): local processes (default), ``"serial"``, ``"dask"``,
  a scheduler address or a ``distributed.Client`` (:mod:`ctrqp.batch.dask_engine`);
* the per-chunk work is :func:`ctrqp.batch.kernel.evaluate_chunk`, the one seam;
* map files: :mod:`ctrqp.batch.spec` (``ctrqp map FILE.toml``).
"""

from ctrqp.batch.engines import LocalEngine, SerialEngine
from ctrqp.batch.inputs import SEGMENT, Grid, Samples
from ctrqp.batch.quantities import QUANTITIES, Quantity
from ctrqp.batch.runner import chunk_size, evaluate, resolve_engine, stream
from ctrqp.batch.sinks import read_output
from ctrqp.batch.status import STATUS_NAMES

__all__ = ["QUANTITIES", "SEGMENT", "STATUS_NAMES", "Grid", "LocalEngine", "Quantity",
           "Samples", "SerialEngine", "chunk_size", "evaluate", "read_output", "resolve_engine",
           "stream"]
