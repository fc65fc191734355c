"""ctrqp: concentric tube robots -- Cosserat-rod mechanics, Jacobian / compliance Hessians by
derivative propagation, manipulability indices and task-based redundancy resolution."""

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
from ctrqp.robot import Robot, Tube, paper_robot

__version__ = "0.1.0"

__all__ = [
    "ConfigurationError",
    "ConvergenceError",
    "CtrqpError",
    "NoSolutionFound",
    "Robot",
    "RobotDefinitionError",
    "ScenarioError",
    "SimulationError",
    "SolverNotAvailable",
    "TaskDefinitionError",
    "Tube",
    "paper_robot",
]
