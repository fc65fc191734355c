"""Benchmarks (``ctrqp bench ...``): timings side by side with a baseline in one run.

:mod:`~ctrqp.bench.mechanics` times the shape solve and the Hessian set (the paper's
Table 3), :mod:`~ctrqp.bench.step` one control step per solver. Benchmarks are not tests:
nothing here asserts a time.
"""

from ctrqp.bench.mechanics import fk, hessian
from ctrqp.bench.step import bench_step

__all__ = ["bench_step", "fk", "hessian"]
