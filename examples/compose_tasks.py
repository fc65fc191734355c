"""Compose a task stack in Python and write the control loop by hand: RR against TSGP (and
the same stack as a QP with every installed backend).

Scenario 1 of the paper without a task file: the tip goes round a 30 mm square, one
controller iteration of dt = 0.5 s per point; TSGP climbs the joint-limit weighted tip VMI in
the null space of the tracking rows. The loop is the paper's (Section V)::

    cfg = Configuration(robot, q0)
    for target in square.points:
        tip.set_target(target)                  # re-target the tracking task
        out = solver.solve(cfg, stack, dt)      # q-dot from the stack at cfg
        cfg = cfg.integrate(out.qdot, dt)       # the next state, same equilibrium branch

    python examples/compose_tasks.py
"""

from __future__ import annotations

import numpy as np
import qpsolvers

import ctrqp
from ctrqp import manipulability as mu
from ctrqp.scene import Trajectory
from ctrqp.solvers import QP, RR, TSGP, Solver
from ctrqp.tasks import JointLimits, Manipulability, Task, TipPosition
from ctrqp.weights import joint_limit_weights

DT = 0.5


def run(robot, q0, square: Trajectory, solver: Solver, stack: list[Task]) -> dict:
    """The loop, recording the position error and the weighted tip VMI after each step."""
    tip = stack[0]
    cfg = ctrqp.Configuration(robot, q0)
    errors, vmis = [], []
    for target in square.points:
        tip.set_target(target)
        out = solver.solve(cfg, stack, DT)
        cfg = cfg.integrate(out.qdot, DT)
        errors.append(float(np.linalg.norm(cfg.tip - target)))
        kin = cfg.kinematics()
        vmis.append(mu.vmi(kin.Jp, w=joint_limit_weights(robot, cfg.q)).value)
    return {"position_error": np.array(errors), "vmi_weighted": np.array(vmis)}


def main(argv=None) -> dict:
    robot = ctrqp.paper_robot()
    q0 = robot.q_from(alpha=np.deg2rad([72.0, -156.0, -157.0]), gamma=[0.110, 0.073, 0.042])
    p0 = robot.solve(q0).tip_position
    side = 0.030
    e1, e2 = np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0])  # first edge -y, then +x
    corners = [p0, p0 + side * e1, p0 + side * (e1 + e2), p0 + side * e2]
    square = Trajectory.polyline(corners, points_per_segment=25, closed=True)

    rr_stack: list[Task] = [TipPosition(), JointLimits(robot)]
    # adaptive gain: null-space motion = 2 x the tracking motion (W-norm), capped at 20
    tsgp_stack: list[Task] = [TipPosition(), JointLimits(robot),
                              Manipulability("vmi", weighted=True, gain=20.0, adaptive=2.0)]
    results = {"rr": run(robot, q0, square, RR(), rr_stack),
               "tsgp": run(robot, q0, square, TSGP(), tsgp_stack)}
    for backend in qpsolvers.available_solvers:  # the same stack as a QP, every backend
        results[f"qp:{backend}"] = run(robot, q0, square, QP(backend), tsgp_stack)
    for name, rec in results.items():
        print(f"{name:12s} max error {rec['position_error'].max() * 1e3:7.3f} mm   weighted "
              f"VMI min {rec['vmi_weighted'].min():.2e} mean {rec['vmi_weighted'].mean():.2e}")
    return results


if __name__ == "__main__":
    main()
