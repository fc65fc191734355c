"""What the robot works in: desired tip trajectories and obstacles with their distance queries.

:mod:`~ctrqp.scene.trajectory` holds :class:`Trajectory`; :mod:`~ctrqp.scene.solids` the
obstacles (solids with a signed distance and its normal, point clouds);
:mod:`~ctrqp.scene.queries` the closest-point search the paper's obstacle rows and the
recorder share, the clearance, and the barrier's points.
"""

from ctrqp.scene.queries import (
    CloudQuery,
    Contact,
    barrier_minima,
    barrier_points,
    clearance,
    merged_cloud,
)
from ctrqp.scene.solids import Capsule, Cuboid, Obstacle, PointCloud, Sphere
from ctrqp.scene.trajectory import Trajectory

__all__ = ["Capsule", "CloudQuery", "Contact", "Cuboid", "Obstacle", "PointCloud", "Sphere",
           "Trajectory", "barrier_minima", "barrier_points", "clearance", "merged_cloud"]
