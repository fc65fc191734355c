"""The closed control loop of the paper's simulation study (Section V).

For each point of a desired tip trajectory the controller is given **one iteration** of length
``dt`` (0.5 s in the paper) to move the robot toward it. One step (:func:`control_step`):

1. re-target the tasks that follow the trajectory (:meth:`Task.set_target
   <ctrqp.tasks.Task.set_target>`);
2. ask the solver for ``q-dot`` at the current :class:`~ctrqp.configuration.Configuration`
   (it computes the kinematics the stack needs: Jacobians, Hessians, body points);
3. **the joint-space guard**, the same for every controller: a step that would leave the
   joint space (:attr:`ctrqp.description.RobotDescription.joint_space`, with the margin
   :data:`GUARD_MARGIN`) is scaled back along its direction to stay inside, and the event is
   recorded (the fraction ``tau < 1`` of the step that was kept);
4. integrate ``q <- q + q-dot dt`` (explicit Euler, the paper's single iteration) into the
   next configuration, warm-started from the current shape (the run follows one equilibrium
   branch).

The same loop written by hand::

    cfg = Configuration(robot, q0, wrench)
    for target in trajectory.points:
        retarget(stack, target)
        out = solver.solve(cfg, stack, dt)
        qdot, tau = guard(cfg, out.qdot, dt)
        cfg = cfg.integrate(qdot, dt)

:func:`simulate` runs it and records every state (:class:`~ctrqp.recorder.Recorder`). A run
stops only when the mechanics (no equilibrium at the new joints) or the controller fails:
:class:`~ctrqp.errors.SimulationError` names the step and the reason, and its ``result``
keeps everything recorded before (``completed`` is ``False``).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ctrqp.configuration import Configuration
from ctrqp.description import JOINT_MARGIN, RobotDescription
from ctrqp.errors import (
    CompressiveLoadWarning,
    ConfigurationError,
    ConvergenceError,
    CtrqpError,
    JointSpeedWarning,
    NoSolutionFound,
    SimulationError,
    TargetReachWarning,
    UnstableEquilibriumWarning,
)
from ctrqp.indices import DEFAULT_INDEX, INDICES
from ctrqp.mechanics.loads import warn_compressive_load
from ctrqp.recorder import Recorder, unit_direction
from ctrqp.results import SimulationResult
from ctrqp.scene.solids import Obstacle
from ctrqp.scene.trajectory import Trajectory
from ctrqp.solvers import Solver, make_solver
from ctrqp.solvers.result import SolverResult
from ctrqp.tasks import Equality, Task, check_stack, optimised_index

__all__ = ["GUARD_MARGIN", "MAX_SPLITS", "Step", "control_step", "guard", "retarget",
           "simulate"]

GUARD_MARGIN = 0.5 * JOINT_MARGIN
"""Distance (m) the guard keeps from the joint-space boundary: half the margin the limit-safe
solvers keep (:data:`ctrqp.description.JOINT_MARGIN`), so that their steps never trigger it."""


def retarget(stack: Sequence[Task], target) -> None:
    """Move every task of ``stack`` that follows the trajectory to ``target`` (m)."""
    for task in stack:
        if task.tracks_trajectory:
            task.set_target(np.array(target, dtype=float))


def guard(cfg: Configuration, qdot: np.ndarray, dt: float,
          margin: float = GUARD_MARGIN) -> tuple[np.ndarray, float]:
    """``(tau q-dot, tau)`` with the largest ``tau`` in ``[0, 1]`` that keeps ``q + tau q-dot dt``
    in the joint space, ``margin`` inside (or no closer than ``q`` already is)."""
    tau = cfg.robot.joint_space.step_fraction(cfg.q, np.asarray(qdot) * dt, margin)
    return np.asarray(qdot) * tau, tau


MAX_SPLITS = 5
"""How many times the step checks may split one iteration."""

KINK_OVERSHOOT = 1e-6
"""How far past a kink (m, along its normal) a step split there ends, so that the re-plan
uses the one-sided Jacobians of the far side."""

KINK_NEAR = 1e-5
"""Distance (m, of ``|K q + e|``) within which a kink counts as met at the same point as the
one just crossed (:func:`_past_kink`)."""


@dataclass(frozen=True)
class Step:
    """One iteration of the loop: the configuration reached, the solver's (first) answer,
    the mean joint velocity applied over the step, the guard's smallest fraction ``guard``
    (1: every step was kept whole) and how many times the step was halved (``splits``)."""

    configuration: Configuration
    result: SolverResult
    qdot: np.ndarray
    guard: float
    splits: int = 0


class OnKink(Task):
    """An equality row that puts the step on the kink ``k`` of the robot's forward map and
    slides along it (``K_k q-dot = -(K_k q + e_k) / dt``, see
    :class:`ctrqp.description.Kinks`): used by the loop where the plans from both sides of a
    kink point across it."""

    def __init__(self, robot: RobotDescription, k: int) -> None:
        super().__init__(name=f"kink:{robot.kinks.names[k]}")
        self.row = robot.kinks.K[k]
        self.offset = float(robot.kinks.e[k])

    def equality(self, kin, dt) -> Equality:
        return Equality(self.row[None, :], np.array([-(self.row @ kin.q + self.offset) / dt]),
                        ("row",))


def _step(cfg: Configuration, stack: Sequence[Task], solver: Solver,
          dt: float) -> tuple[SolverResult, np.ndarray, float]:
    out = solver.solve(cfg, stack, dt)
    qdot, tau = guard(cfg, out.qdot, dt)
    return out, qdot, tau


def control_step(cfg: Configuration, stack: Sequence[Task], solver: Solver, dt: float, *,
                 splits: int = MAX_SPLITS) -> Step:  # long: the checks of one iteration
    """One iteration: ``q-dot`` from the solver at ``cfg``, the joint-space guard, then
    ``cfg.integrate(q-dot, dt)``.

    Solvers with a step check (:attr:`Solver.step_check <ctrqp.solvers.base.Solver.step_check>`,
    m; TSGP and the QP by default) have their steps checked against the mechanics, up to
    ``splits`` times per iteration:

    * **kinks** -- a step that crosses a kink of the forward map
      (:attr:`ctrqp.description.RobotDescription.kinks`) is taken up to just past the kink and
      re-planned there, with the Jacobians of the far side, for the rest of the interval;
      where the plan from the far side points back across the same kink, the step is
      re-planned on the kink (:class:`OnKink`, unless that leaves the solver no solution);
      with no re-plan left, a step stops at the kink instead of crossing it, and a step
      that a task does not admit is not taken at all;
    * **prediction** -- a step whose tip lands farther than ``step_check`` from its own
      first-order prediction ``p + Jp q-dot dt`` crossed another nonlinearity the Jacobian
      did not see (a near-singular configuration, a large null-space motion), and a step
      that a task does not admit (:meth:`Task.admits <ctrqp.tasks.Task.admits>`: an
      obstacle barrier's clearance): only its first half is taken and the rest of the
      interval re-planned from there.
    """
    out, qdot, tau = _step(cfg, stack, solver, dt)
    check = solver.step_check
    if check is None:
        return Step(cfg.integrate(qdot, dt), out, qdot, tau)
    kinks = cfg.robot.kinks
    crossing = kinks.first_crossing(cfg.q, qdot * dt)
    if splits == 0:  # no re-plan left: stop at a kink rather than cross it unchecked
        t = 1.0 if crossing is None else crossing[0]
        last = cfg.integrate(qdot, t * dt)
        if not _admitted(stack, last):  # a step a task refuses is not taken
            return Step(cfg, out, 0.0 * qdot, tau)
        return Step(last, out, t * qdot, tau)
    t = 1.0
    if crossing is not None:
        rate = abs(float(kinks.K[crossing[1]] @ qdot)) * dt
        t = min(1.0, crossing[0] + KINK_OVERSHOOT / rate)
    part = cfg.integrate(qdot, t * dt)
    predicted = cfg.tip + cfg.kinematics().Jp @ (qdot * t * dt)
    missed = np.linalg.norm(part.tip - predicted) > check
    if missed or not _admitted(stack, part):  # halve (until admitted) and re-plan
        t *= 0.5
        part = cfg.integrate(qdot, t * dt)
        while not _admitted(stack, part) and t > 2.0 ** -MAX_SPLITS:
            t *= 0.5
            part = cfg.integrate(qdot, t * dt)
        if not _admitted(stack, part):
            t, part = 0.0, cfg
        rest = control_step(part, stack, solver, (1.0 - t) * dt, splits=splits - 1)
    elif t < 1.0 and crossing is not None:  # a kink: re-plan from its far side
        rest = _past_kink(part, stack, solver, (1.0 - t) * dt, crossing[1], splits - 1)
    else:
        return Step(part, out, qdot, tau)
    mean = (rest.configuration.q - cfg.q) / dt
    return Step(rest.configuration, out, mean, min(tau, rest.guard), rest.splits + 1)


def _admitted(stack: Sequence[Task], cfg: Configuration) -> bool:
    return all(task.admits(cfg.shape) for task in stack)


def _past_kink(cfg: Configuration, stack: Sequence[Task], solver: Solver, dt: float, k: int,
               splits: int) -> Step:
    """The rest of an iteration from just past kink ``k``: re-planned there, on a kink
    (:class:`OnKink`) where the plan from this side points back across ``k``, or across
    another kink within :data:`KINK_NEAR` (where two kinks meet, the plans from either side
    of one point across the other: the step then slides along both)."""
    kinks = cfg.robot.kinks
    back = kinks.first_crossing(cfg.q, _step(cfg, stack, solver, dt)[1] * dt)
    if back is None or not (back[1] == k or abs(kinks.values(cfg.q)[back[1]]) <= KINK_NEAR):
        return control_step(cfg, stack, solver, dt, splits=splits)
    slide = OnKink(cfg.robot, back[1])
    if all(x.name != slide.name for x in stack):
        try:
            return control_step(cfg, [*stack, slide], solver, dt, splits=splits)
        except NoSolutionFound:  # no room for the extra row: re-plan without it
            pass
    return control_step(cfg, stack, solver, dt, splits=splits)


def _reason(exc: CtrqpError) -> str:
    """What went wrong in a step, by the kind of error."""
    if isinstance(exc, ConfigurationError):
        return f"the update leaves the valid joint space: {exc}"
    if isinstance(exc, ConvergenceError):
        return f"no equilibrium at the new configuration: {exc}"
    return f"the controller could not answer: {type(exc).__name__}: {exc}"


def _checked(trajectory, solver, dt, index, index_sense, controller,
             stack) -> tuple[Trajectory, Solver, float, str, str, str]:
    """Validated ``(trajectory, solver, dt, controller name, index, its sense)`` of
    :func:`simulate` (``index="auto"`` and ``index_sense=None`` resolved for ``stack``)."""
    if index == "auto":
        index = optimised_index(stack) or DEFAULT_INDEX
    if index not in INDICES:
        raise ValueError(f"index must be 'auto' or one of {tuple(INDICES)}, got {index!r}")
    if index_sense is None:
        index_sense = INDICES[index].sense
    if index_sense not in ("max", "min"):
        raise ValueError(f"index_sense must be 'max' or 'min', got {index_sense!r}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    if not isinstance(trajectory, Trajectory):
        trajectory = Trajectory(np.asarray(trajectory, dtype=float))
    if isinstance(solver, str):
        controller = controller or solver
        solver = make_solver(solver)
    if not isinstance(solver, Solver):
        raise ValueError(f"solver must be a ctrqp Solver or a name, got {solver!r}")
    return trajectory, solver, float(dt), controller or solver.name, index, index_sense


def simulate(robot: RobotDescription, q0, trajectory: Trajectory | np.ndarray,
             stack: Sequence[Task], solver: Solver | str, *, dt: float = 0.5, wrench=None,
             obstacles: Sequence[Obstacle] = (), controller: str | None = None,
             scenario: str = "scenario", index: str = "auto",
             index_sense: str | None = None, compliance_direction=None, progress: bool = False,
             raise_on_failure: bool = True, keep_shapes: bool = True) -> SimulationResult:
    """Run the closed loop of the module notes and return what it recorded.

    ``stack``: tasks (those that follow the trajectory re-targeted each step); ``solver``: a
    solver or a name (:func:`~ctrqp.solvers.make_solver`); ``wrench``: ``[F, L]`` at the tip
    (world frame); ``index``: the optimised index (``"auto"``: :func:`~ctrqp.tasks.optimised_index`,
    else :data:`~ctrqp.indices.DEFAULT_INDEX`), ``index_sense``: ``"max"`` / ``"min"`` (default:
    its own); ``compliance_direction``: the recorded compliance's ``nu`` (default: the force's, or
    -e3); ``keep_shapes=False``: no backbones.

    Raises :class:`SimulationError` (with ``.step`` and the partial ``.result``) if a step
    fails and ``raise_on_failure``; otherwise returns the partial result with ``error`` set.
    """
    stack = check_stack(stack)
    path, step_solver, dt, name, index, index_sense = _checked(
        trajectory, solver, dt, index, index_sense, controller, stack)
    w = np.zeros(6) if wrench is None else np.asarray(wrench, dtype=np.float64)
    q0 = robot.check_q(q0).copy()
    rec = Recorder(controller=name, scenario=scenario, dt=dt, q0=q0,
                   trajectory=path, obstacles=obstacles, index=index,
                   index_sense=index_sense, compliance_direction=unit_direction(
                       compliance_direction, w), keep_shapes=keep_shapes)

    def fail(step: int, why: str, exc: BaseException) -> SimulationResult:
        where = np.round(path.points[step], 6).tolist()
        msg = f"{name}: step {step} of {len(path)} (target {where} m) failed: {why}"
        res = rec.finish(msg, step)
        if raise_on_failure:
            raise SimulationError(msg, step=step, result=res) from exc
        return res

    with warnings.catch_warnings():  # suspect steps are recorded, and warned of once
        warnings.simplefilter("ignore", UnstableEquilibriumWarning)
        warnings.simplefilter("ignore", CompressiveLoadWarning)
        try:
            cfg = Configuration(robot, q0, w, check_stability=False)  # recorded per step
        except CtrqpError as exc:
            return fail(0, f"the start configuration has no equilibrium: {exc}", exc)
        rec.start_at(cfg)
        start = cfg.shape
        with _progress(progress, len(path), f"{scenario}/{name}") as bar:
            for k, target in enumerate(path.points):
                t0 = time.perf_counter()
                try:
                    retarget(stack, target)
                    step = control_step(cfg, stack, step_solver, dt)
                    cfg = step.configuration
                    rec.record(cfg, step.result, step.qdot, step.guard, target, stack, t0)
                except CtrqpError as exc:
                    return fail(k, _reason(exc), exc)
                bar.update(rec.rows["position_error"][-1])
    result = rec.finish()
    warn_compressive_load(start, stacklevel=3)
    _warn_suspect(result)
    return result


SUSPECT_FACTOR = 2.0
"""A run warns when a step's target lay more than this many step reaches away, or when it
applied joint velocities more than this many times their limits."""


def _warn_suspect(result: SimulationResult) -> None:
    """One warning per kind for a run whose results are suspect: elastically unstable
    equilibria or snaps (:class:`~ctrqp.errors.UnstableEquilibriumWarning`), joint speeds far
    beyond the stack's limits (:class:`~ctrqp.errors.JointSpeedWarning`), targets far
    beyond one step's reach (:class:`~ctrqp.errors.TargetReachWarning`)."""
    who = f"{result.controller} on {result.scenario}"
    unstable = np.flatnonzero(result.stability_index > 0)
    snaps = np.flatnonzero(result.snap)
    if len(unstable) or len(snaps):
        first = f", the first at step {unstable[0]}" if len(unstable) else ""
        warnings.warn(UnstableEquilibriumWarning(
            f"{who}: {len(unstable)} of {result.steps} steps on elastically unstable "
            f"equilibria{first}; snap events at steps {snaps.tolist()}"), stacklevel=3)
    fast = np.flatnonzero(result.speed_ratio > SUSPECT_FACTOR)
    if len(fast):
        k = int(np.argmax(result.speed_ratio))
        warnings.warn(JointSpeedWarning(
            f"{who}: joint velocities beyond {SUSPECT_FACTOR:g} times their limits at "
            f"{len(fast)} step(s), up to {result.speed_ratio[k]:.3g} times at step {k} (the "
            f"controller does not honour VelocityLimits; a QP or a limit-safe RR / TSGP "
            f"does)"), stacklevel=3)
    ratio = result.target_distance / result.step_reach
    far = np.flatnonzero(ratio > SUSPECT_FACTOR)
    if len(far):
        k = int(far[np.argmax(ratio[far])])
        warnings.warn(TargetReachWarning(
            f"{who}: the trajectory moves beyond {SUSPECT_FACTOR:g} step reaches at {len(far)} "
            f"step(s), the most {result.target_distance[k] * 1e3:.3g} mm at step {k} (reach "
            f"{result.step_reach[k] * 1e3:.3g} mm): a finer trajectory or a longer dt"),
            stacklevel=3)


class _progress:
    """A tqdm bar (or nothing) showing the last position error."""

    def __init__(self, enabled: bool, total: int, desc: str) -> None:
        self.bar = None
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="step", leave=False)

    def __enter__(self) -> _progress:
        return self

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.close()

    def update(self, error: float) -> None:
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(err=f"{error * 1e3:.2f}mm")
