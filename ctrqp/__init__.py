"""ctrqp: concentric tube robots -- Cosserat-rod mechanics, Jacobian / compliance Hessians by
derivative propagation, manipulability indices and task-based redundancy resolution."""

import ctrqp.kernel_cache  # noqa: F401  first: numba's cache of the kernels = their sources
from ctrqp.configuration import Configuration
from ctrqp.description import RobotDescription, Tube
from ctrqp.errors import (
    ConfigurationError,
    ConvergenceError,
    CtrqpError,
    CtrqpWarning,
    NoSolutionFound,
    RobotDefinitionError,
    ScenarioError,
    SimulationError,
    SolverNotAvailable,
    TaskDefinitionError,
    UnstableEquilibriumWarning,
)
from ctrqp.robot import Robot, four_tube_robot, paper_robot, two_tube_robot
from ctrqp.version import __version__

__all__ = [
    "Configuration",
    "ConfigurationError",
    "ConvergenceError",
    "CtrqpError",
    "CtrqpWarning",
    "NoSolutionFound",
    "Robot",
    "RobotDefinitionError",
    "RobotDescription",
    "ScenarioError",
    "SimulationError",
    "SolverNotAvailable",
    "TaskDefinitionError",
    "Tube",
    "UnstableEquilibriumWarning",
    "__version__",
    "four_tube_robot",
    "paper_robot",
    "two_tube_robot",
]
