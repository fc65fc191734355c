"""Compatibility alias of the 0.1 module ``ctrqp.simulation`` (kept for existing scripts).

The 0.1 module was split by concern: the loop is :mod:`ctrqp.control`, what a run records
:mod:`ctrqp.results` (and :mod:`ctrqp.recorder`), trajectories and obstacles
:mod:`ctrqp.scene`, the recorded indices :mod:`ctrqp.indices`. Import from those in new code.
"""

from ctrqp.control import simulate
from ctrqp.indices import index_names
from ctrqp.results import SimulationResult, named_results, to_jsonable
from ctrqp.scene import Cuboid, Obstacle, PointCloud, Trajectory, clearance
from ctrqp.solvers import make_solver

INDEX_NAMES = index_names()
"""The recorded index names (the registry is :data:`ctrqp.indices.INDICES`)."""

obstacle_distance = clearance
"""0.1 name of :func:`ctrqp.scene.clearance`."""

__all__ = ["INDEX_NAMES", "Cuboid", "Obstacle", "PointCloud", "SimulationResult", "Trajectory",
           "make_solver", "named_results", "obstacle_distance", "simulate", "to_jsonable"]
