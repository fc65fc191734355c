"""Declarative scenarios: TOML task files -> robot, start, trajectory, load, obstacles, task
stack and the controllers to compare.

A file (see ``tasks/*.toml`` for the paper's three scenarios)::

    name = "square"                    # optional, default: the file's stem
    description = "..."
    dt = 0.5                           # s per trajectory point (one controller iteration)

    [robot]                            # preset = "paper" (Table 2), or tubes = [{...}, ...]
    preset = "paper"

    [start]                            # alpha (rad) or alpha_deg, and gamma (m); or q
    alpha_deg = [0, 120, -60]
    gamma = [0.08, 0.08, 0.06]

    [trajectory]                       # square | polyline | line | circle | points
    type = "square"
    origin = "tip"                     # coordinates relative to the start tip, or "world"
    side = 0.03
    first = [1, 0, 0]                  # direction of the first edge, then of the second
    second = [0, 1, 0]
    points_per_side = 20

    [load]                             # constant tip wrench (world frame)
    force = [0, 0, -0.25]
    moment = [0, 0, 0]

    [[obstacles]]                      # cuboid (solid box, sampled on its surface) | points
    type = "cuboid"
    center = [0.0, 0.0, 0.1]
    size = [0.01, 0.01, 0.01]
    spacing = 0.002
    origin = "world"

    [[tasks]]                          # any ctrqp.tasks class, snake_case: tip_position,
    type = "tip_position"              # joint_limits, manipulability, obstacle_avoidance,
    gain = 1.0                         # body_velocity, velocity_limits; other keys are
                                       # the class's keyword arguments
    [[tasks]]
    type = "manipulability"
    kind = "vmi"
    weighted = true
    gain = 5.0
    controllers = ["tsgp", "qp"]       # optional: only these controllers get the task

    [metrics]
    index = "vmi_weighted"             # the compared index: auto (default) | vmi |
    sense = "max"                      #   vmi_weighted | oriented_vmi | oriented_cmi |
                                       #   stability; max or min

    [[controllers]]                    # compared in this order
    type = "rr"                        # rr | dls | tsgp | qp | qp:<backend>
    [[controllers]]
    type = "dls"
    damping = 0.001                    # other keys: the solver's keyword arguments
    name = "dls"                       # optional (default: type)

Conventions: SI units; ``origin = "tip"`` makes trajectory coordinates (and obstacle centres
with ``origin = "tip"``) offsets from the tip of the start configuration under the load.
``tip_position`` tasks get their target from the trajectory every step; ``joint_limits``
and ``obstacle_avoidance`` get the robot and the obstacle cloud from the file; a
``manipulability`` task may name an ``obstacle_avoidance`` task by its ``name`` in
``obstacle = "..."``. Every unknown key, wrong type or bad value raises
:class:`~ctrqp.errors.ScenarioError` naming the file, the key and the reason.
"""

from ctrqp.scenario.model import ControllerSpec, Scenario, TaskSpec
from ctrqp.scenario.parse import load_scenario, parse_scenario

__all__ = ["ControllerSpec", "Scenario", "TaskSpec", "load_scenario", "parse_scenario"]
