"""A parsed task file: its controllers and tasks as specs, and :class:`Scenario`, which builds
the task stacks and runs the controllers."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ctrqp.control import simulate
from ctrqp.errors import CtrqpError, ScenarioError
from ctrqp.results import SimulationResult
from ctrqp.robot import Robot
from ctrqp.scene import Obstacle, Trajectory, merged_cloud
from ctrqp.solvers import Solver, make_solver, parse_spec
from ctrqp.tasks import Task

__all__ = ["ControllerSpec", "Scenario", "TaskSpec"]


@dataclass(frozen=True)
class TaskSpec:
    """One ``[[tasks]]`` entry: the class, its keyword arguments and the controllers it is
    given to (``None``: all)."""

    kind: str
    cls: type[Task]
    options: dict[str, Any]
    controllers: tuple[str, ...] | None
    key: str
    name: str

    def applies_to(self, controller: ControllerSpec, listed: Sequence[str] = ()) -> bool:
        """Whether the task goes to ``controller``: its name is among :attr:`controllers`, or
        its kind is and that entry is not the name of another ``listed`` controller."""
        if self.controllers is None:
            return True
        if controller.name in self.controllers:
            return True
        return controller.kind in self.controllers and controller.kind not in listed


@dataclass(frozen=True)
class ControllerSpec:
    """One ``[[controllers]]`` entry. ``kind`` is a registered solver name
    (:data:`ctrqp.solvers.SOLVERS`), ``backend`` its spec argument (the QP backend, '' for the
    default), ``name`` the key in reports."""

    name: str
    kind: str
    backend: str
    options: dict[str, Any]

    @property
    def spec(self) -> str:
        return f"{self.kind}:{self.backend}" if self.backend else self.kind

    def make(self) -> Solver:
        """A fresh solver object."""
        return make_solver(self.spec, **self.options)


@dataclass
class Scenario:
    """A parsed task file; :meth:`run` and :meth:`compare` execute it."""

    name: str
    description: str
    source: str
    robot: Robot
    q0: np.ndarray
    trajectory: Trajectory
    dt: float
    wrench: np.ndarray
    obstacles: tuple[Obstacle, ...]
    tasks: tuple[TaskSpec, ...]
    controllers: tuple[ControllerSpec, ...]
    index: str = "vmi_weighted"
    index_sense: str = "max"
    compliance_direction: np.ndarray | None = None
    tip0: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))

    # ------------------------------------------------------------------ building
    @property
    def obstacle_cloud(self) -> np.ndarray | None:
        """All obstacle points stacked (M x 3), or ``None``."""
        return merged_cloud(self.obstacles)

    def controller(self, name: str | None = None) -> ControllerSpec:
        """The controller named ``name`` (or of that kind / spec); the first TSGP (else the
        first listed) when ``None``. An unlisted valid spec (e.g. ``"qp:clarabel"``) gives a
        controller with default options."""
        if name is None:
            for c in self.controllers:
                if c.kind == "tsgp":
                    return c
            return self.controllers[0]
        for attr in ("name", "spec", "kind"):
            for c in self.controllers:
                if getattr(c, attr) == name:
                    return c
        kind, backend = parse_spec(name)
        # a QP with another backend: reuse the listed QP's options
        for c in self.controllers:
            if c.kind == kind:
                return ControllerSpec(name=name, kind=kind, backend=backend, options=c.options)
        return ControllerSpec(name=name, kind=kind, backend=backend, options={})

    def build_stack(self, controller: ControllerSpec | str | None = None) -> list[Task]:
        """Fresh task objects for ``controller`` (tip targets are set by the simulation)."""
        if not isinstance(controller, ControllerSpec):
            controller = self.controller(controller)
        built: dict[str, Any] = {}
        stack = []
        for spec in self.tasks:
            task = _instantiate(self, spec, built)
            built[spec.name] = task
            if spec.applies_to(controller, [c.name for c in self.controllers]):
                stack.append(task)
        return stack

    # ------------------------------------------------------------------ running
    def run(self, controller: ControllerSpec | str | None = None, *, progress: bool = False,
            raise_on_failure: bool = True) -> SimulationResult:
        """Simulate one controller from the start configuration."""
        if not isinstance(controller, ControllerSpec):
            controller = self.controller(controller)
        try:
            solver = controller.make()
        except (CtrqpError, TypeError, ValueError) as exc:
            raise ScenarioError(f"{self.source}: controllers: cannot build {controller.name!r}:"
                                f" {exc}") from exc
        return simulate(self.robot, self.q0, self.trajectory, self.build_stack(controller),
                        solver, dt=self.dt, wrench=self.wrench, obstacles=self.obstacles,
                        controller=controller.name, scenario=self.name, index=self.index,
                        index_sense=self.index_sense,
                        compliance_direction=self.compliance_direction, progress=progress,
                        raise_on_failure=raise_on_failure)

    def compare(self, controllers: Sequence[str] | None = None, *,
                progress: bool = False) -> dict[str, SimulationResult]:
        """Run every listed controller (or those named) from the same start. A run that
        fails is kept with ``completed = False`` and its ``error``."""
        specs = (self.controllers if controllers is None
                 else tuple(self.controller(c) for c in controllers))
        return {c.name: self.run(c, progress=progress, raise_on_failure=False) for c in specs}


def _instantiate(scn: Scenario, spec: TaskSpec, built: dict[str, Any]) -> Task:
    """The task of ``spec``, with the inputs the scenario provides (:attr:`Task.file_inputs`)."""
    inputs = {"robot": scn.robot, "obstacles": scn.obstacles, "target": None}
    kwargs = {**{k: inputs[k] for k in spec.cls.file_inputs}, **spec.options}
    if isinstance(kwargs.get("obstacle"), str):
        ref = kwargs["obstacle"]
        if ref not in built:
            raise ScenarioError(f"{scn.source}: {spec.key}.obstacle: no earlier task named "
                                f"{ref!r} (define the obstacle_avoidance task first)")
        kwargs["obstacle"] = built[ref]
    try:
        return spec.cls(**kwargs)
    except (CtrqpError, TypeError, ValueError) as exc:
        raise ScenarioError(f"{scn.source}: {spec.key}: invalid {spec.kind} task: {exc}"
                            ) from exc
