"""ctrqp: concentric tube robots -- Cosserat-rod mechanics, Jacobian / compliance Hessians by
derivative propagation, manipulability indices and task-based redundancy resolution."""

from ctrqp.description import RobotDescription, Tube
from ctrqp.errors import (
    ConfigurationError,
    ConvergenceError,
    CtrqpError,
    NoSolutionFound,
    RobotDefinitionError,
    ScenarioError,
    SimulationError,
    SolverNotAvailable,
    TaskDefinitionError,
)
from ctrqp.robot import Robot, four_tube_robot, paper_robot, two_tube_robot

__version__ = "0.1.0"

__all__ = [
    "ConfigurationError",
    "ConvergenceError",
    "CtrqpError",
    "NoSolutionFound",
    "Robot",
    "RobotDefinitionError",
    "RobotDescription",
    "ScenarioError",
    "SimulationError",
    "SolverNotAvailable",
    "TaskDefinitionError",
    "Tube",
    "four_tube_robot",
    "paper_robot",
    "two_tube_robot",
]
