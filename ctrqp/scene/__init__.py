"""What the robot works in: desired tip trajectories and obstacles with their distance queries.

:mod:`~ctrqp.scene.trajectory` holds :class:`Trajectory`; :mod:`~ctrqp.scene.obstacles` the
obstacles (solids with a signed distance, point clouds) and the one closest-point search
between a backbone and an obstacle cloud that the obstacle task and the recorder share.
"""

from ctrqp.scene.obstacles import (
    CloudQuery,
    Contact,
    Cuboid,
    Obstacle,
    PointCloud,
    clearance,
    merged_cloud,
)
from ctrqp.scene.trajectory import Trajectory

__all__ = ["CloudQuery", "Contact", "Cuboid", "Obstacle", "PointCloud", "Trajectory",
           "clearance", "merged_cloud"]
