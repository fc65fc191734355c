"""Recording a run step by step into a :class:`~ctrqp.results.SimulationResult`.

At every recorded state :class:`Recorder` stores the joints, the applied joint velocity, the
tip and target, the position error, every registered index (:mod:`ctrqp.indices`), the
obstacle clearance and the point of interest (the backbone point closest to the obstacles,
:class:`~ctrqp.scene.CloudQuery`), the elastic stability index and snap events (a change of
the index from the previous state, or a warm-started solve that lost its branch), the
solver's report and the backbone.

The kinematics of a recorded state are asked for together with what the next step's stack
needs (Hessians, body points), so the next :meth:`Solver.solve
<ctrqp.solvers.base.Solver.solve>` finds them in the configuration's cache: one
derivative pass per step.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from ctrqp.configuration import Configuration
from ctrqp.indices import INDICES, RecordContext
from ctrqp.results import INT_FIELDS, STEP_FIELDS, SimulationResult
from ctrqp.scene.queries import CloudQuery, clearance, merged_cloud
from ctrqp.scene.solids import Obstacle
from ctrqp.scene.trajectory import Trajectory
from ctrqp.solvers.result import SolverResult
from ctrqp.tasks import Task, stack_kinematics, velocity_bounds

__all__ = ["BRANCH_LOST_METHODS", "REACH_FRACTION", "Recorder"]

REACH_FRACTION = 0.05
"""How far the tip can go in one step without velocity limits, as a fraction of the backbone
length (beyond it the first-order step model is poor)."""

BRANCH_LOST_METHODS = ("snap-through", "cold-fallback", "multistart")
"""Solve methods (:attr:`Shape.method`) of a warm start that did not stay on its branch: a
recorded step solved so is a snap event, as is one whose stability index changed."""


class Recorder:
    """Collects the steps of one run; :meth:`finish` returns the result.

    ``compliance_direction`` is the ``nu`` of the recorded oriented compliance (unit 3-vector).
    ``keep_shapes=False`` keeps no backbones and tip Jacobians (for long runs: the record then
    grows by a few hundred bytes per step).
    """

    def __init__(self, *, controller: str, scenario: str, dt: float, q0: np.ndarray,
                 trajectory: Trajectory, obstacles: Sequence[Obstacle], index: str,
                 index_sense: str, compliance_direction: np.ndarray,
                 keep_shapes: bool = True) -> None:
        self.keep_shapes = keep_shapes
        self.result = SimulationResult(
            controller=controller, scenario=scenario, dt=float(dt), q0=np.array(q0),
            tip0=np.full(3, np.nan), steps_planned=len(trajectory), index_name=index,
            index_sense=index_sense, compliance_direction=compliance_direction.copy(),
            corners=trajectory.corners, has_obstacles=bool(obstacles))
        self.obstacles = tuple(obstacles)
        cloud = merged_cloud(self.obstacles)
        self.query = None if cloud is None else CloudQuery(cloud)
        self.rows: dict[str, list] = {name: [] for name in (*STEP_FIELDS, *INDICES)}
        self.jacobians: list[np.ndarray] = []
        self.stability_index = 0
        self.start = time.perf_counter()

    def start_at(self, cfg: Configuration) -> None:
        """Note the start configuration's tip, stability index and tip Jacobian."""
        self.result.tip0 = cfg.tip
        self.stability_index = cfg.shape.jacobi_test.index
        self.before = (cfg.tip, cfg.kinematics().Jp, cfg.shape.length)

    def _reach(self, target: np.ndarray, bounds: np.ndarray) -> tuple[float, float]:
        """``(distance of the target from the previous one -- the start tip for the first --,
        step reach from the state before the step)``."""
        _, Jp, length = self.before
        tip = self.rows["target"][-1] if self.rows["target"] else self.result.tip0
        reach = REACH_FRACTION * length
        if np.all(np.isfinite(bounds)):
            reach = min(reach, self.result.dt * float(np.linalg.norm(Jp, axis=0) @ bounds))
        return float(np.linalg.norm(target - tip)), reach

    def record(self, cfg: Configuration, out: SolverResult, qdot: np.ndarray, guard: float,
               target: np.ndarray, stack: Sequence[Task], step_start: float) -> None:
        """Record the state ``cfg`` reached by applying ``qdot`` (the solver's ``out.qdot``
        times the guard's fraction ``guard``) toward ``target``."""
        shape = cfg.shape
        contact = None if self.query is None else self.query.contacts(shape)[0]
        extra = () if contact is None else (contact.s,)
        kin = stack_kinematics(cfg, stack, extra)
        ctx = RecordContext(self.result.compliance_direction, contact)
        row = self.rows
        for name, index in INDICES.items():
            row[name].append(index.compute(kin, ctx))
        bounds = velocity_bounds(stack, len(qdot))
        distance, reach = self._reach(np.asarray(target, dtype=float), bounds)
        row["target_distance"].append(distance)
        row["step_reach"].append(reach)
        free = np.isinf(bounds)
        row["speed_ratio"].append(0.0 if free.all() else
                                  float(np.max(np.abs(qdot)[~free] / bounds[~free])))
        self.before = (shape.tip_position, kin.Jp, shape.length)
        dist, s_min, p_min = clearance(shape, self.obstacles)
        tip = shape.tip_position
        row["q"].append(cfg.q.copy())
        row["qdot"].append(np.asarray(qdot, dtype=float))
        row["guard"].append(float(guard))
        row["tip"].append(tip)
        row["target"].append(np.array(target))
        row["position_error"].append(float(np.linalg.norm(tip - target)))
        row["obstacle_distance"].append(dist)
        row["closest_point"].append(p_min)
        row["closest_arc_length"].append(s_min)
        names = [str(a) for a in out.active]
        self.result.active.append(names)
        row["n_active"].append(len(names))
        row["solve_time"].append(float(out.solve_time))
        row["alpha"].append(float(out.alpha))
        row["residual"].append(float(np.max(np.abs(out.residual))))
        stability_index = shape.jacobi_test.index
        row["stability_index"].append(stability_index)
        row["snap"].append(int(stability_index != self.stability_index
                               or shape.method in BRANCH_LOST_METHODS))
        self.stability_index = stability_index
        row["step_time"].append(time.perf_counter() - step_start)
        if self.keep_shapes:
            self.result.backbones.append(shape.positions.copy())
            self.jacobians.append(kin.Jp.copy())

    def finish(self, error: str | None = None, step: int | None = None) -> SimulationResult:
        """The result so far; ``error`` / ``step`` mark a run that stopped."""
        res = self.result
        nq = len(res.q0)
        shapes = {"q": (-1, nq), "qdot": (-1, nq), "tip": (-1, 3), "target": (-1, 3),
                  "closest_point": (-1, 3)}
        for name in STEP_FIELDS:
            if name in INT_FIELDS:
                res.arrays[name] = np.array(self.rows[name], dtype=int)
            else:
                res.arrays[name] = np.array(self.rows[name], dtype=float).reshape(
                    shapes.get(name, (-1,)))
        res.indices = {name: np.array(self.rows[name], dtype=float) for name in INDICES}
        res.tip_jacobian = np.array(self.jacobians, dtype=float).reshape(-1, 3, nq)
        res.error = error
        res.failed_step = step
        res.wall_time = time.perf_counter() - self.start
        return res


def unit_direction(direction, wrench: np.ndarray) -> np.ndarray:
    """The recorded compliance direction: ``direction`` normalised, else the tip force's
    direction, else ``-e3``."""
    if direction is None:
        f = wrench[:3]
        norm = float(np.linalg.norm(f))
        return f / norm if norm > 0 else np.array([0.0, 0.0, -1.0])
    nu = np.asarray(direction, dtype=np.float64)
    norm = float(np.linalg.norm(nu))
    if not (math.isfinite(norm) and norm > 0):
        raise ValueError(f"compliance_direction must be a non-zero 3-vector, got {direction!r}")
    return nu / norm
