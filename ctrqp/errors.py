"""Named exceptions of ctrqp.

Every failure mode of the library raises one of these, with a message that says what is wrong
(which tube, which joint, which task, which step) -- never a NaN or a silent ``None``.
"""

from __future__ import annotations

import numpy as np


class CtrqpError(Exception):
    """Base class of every ctrqp error."""


class RobotDefinitionError(CtrqpError, ValueError):
    """A tube or robot description is physically invalid (geometry, material, limits)."""


class ConfigurationError(CtrqpError, ValueError):
    """A joint vector, wrench or arc length is invalid for the robot it is used with."""


class ConvergenceError(CtrqpError, RuntimeError):
    """The shooting method did not solve the boundary value problem.

    Attributes
    ----------
    residual:
        The smallest finite scaled boundary residual (1/m) reached under the full load, or
        ``inf`` when no iterate stayed finite.
    starts:
        How many initial guesses the search tried (at any load; continuation increments
        excluded).
    load:
        The largest fraction of the wrench under which the load continuation found an
        equilibrium (``nan`` when not even the unloaded problem was solved).
    q, wrench:
        The inputs of the failed solve.
    """

    def __init__(self, message: str, *, residual: float = float("inf"), starts: int = 0,
                 load: float = float("nan"), q=None, wrench=None):
        super().__init__(message)
        self.residual = float(residual)
        self.starts = int(starts)
        self.load = float(load)
        self.q = None if q is None else np.array(q, dtype=float)
        self.wrench = None if wrench is None else np.array(wrench, dtype=float)


class CtrqpWarning(Warning):
    """Base class of every ctrqp warning."""


class UnstableEquilibriumWarning(CtrqpWarning, UserWarning):
    """A solved equilibrium is elastically unstable: its second variation has negative
    eigenvalues (:attr:`ctrqp.mechanics.Shape.stable` is ``False``), so the robot would snap
    away from it under the slightest disturbance."""


class CompressiveLoadWarning(CtrqpWarning, UserWarning):
    """The tip force pushes the robot along its base axis far beyond the Euler buckling load
    of a clamped-free column as long and as stiff as the whole extended robot: the model's
    equilibria there are buckled or unstable, rarely what was meant."""


class JointSpeedWarning(CtrqpWarning, UserWarning):
    """A run applied joint velocities far beyond the velocity limits of its stack (a
    controller that does not honour :class:`~ctrqp.tasks.VelocityLimits`)."""


class TargetReachWarning(CtrqpWarning, UserWarning):
    """A run asked the tip to move far more in one step than the step can reach (a
    trajectory too coarse for its ``dt``, or a target far from the start)."""


class TaskDefinitionError(CtrqpError, ValueError):
    """A task was built with invalid parameters (gain, threshold, shape of a target, ...)."""


class NoSolutionFound(CtrqpError, RuntimeError):
    """A controller could not produce a joint velocity.

    Raised for a singular weighted Jacobian without damping, an infeasible QP, or a QP backend
    that failed. ``problem`` carries what the solver was given (a dict of arrays or a
    ``qpsolvers.Problem``).
    """

    def __init__(self, message: str, *, problem=None):
        super().__init__(message)
        self.problem = problem


class SolverNotAvailable(CtrqpError, ValueError):
    """A QP backend name is unknown or the backend is not installed."""


class SceneError(CtrqpError, ValueError):
    """A trajectory or an obstacle is malformed (shape, non-finite values, sizes)."""


class ScenarioError(CtrqpError, ValueError):
    """A scenario (task) file is malformed: names the file, the key and the reason."""


class SimulationError(CtrqpError, RuntimeError):
    """A closed-loop run stopped: says at which step and why; ``result`` holds what was recorded."""

    def __init__(self, message: str, *, step: int, result=None):
        super().__init__(message)
        self.step = step
        self.result = result


class BatchError(CtrqpError, ValueError):
    """A batch evaluation (:mod:`ctrqp.batch`) was given malformed input: the shape of the
    joint vectors or wrenches, an unknown quantity, a missing direction, a bad chunk size or
    engine, or a map spec that cannot be evaluated."""


class SchedulerError(CtrqpError, ConnectionError):
    """The Dask scheduler of a batch run cannot be reached (address, timeout), or the
    distributed extra (``pip install -e ".[distributed]"``) is not installed."""


class BatchInterrupted(KeyboardInterrupt):
    """A batch run was interrupted (Ctrl-C): the workers were stopped and ``results`` holds
    every finished chunk (rows of the others carry the status ``not_run``)."""

    def __init__(self, message: str, *, results=None):
        super().__init__(message)
        self.results = results
