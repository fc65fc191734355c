"""Hard joint limits: only the QP controller honours inequalities.

The tip is pulled back 40 mm along its own axis, which drives the exposed length of tube 1 to
its 10 mm lower limit. TSGP (soft, adaptive joint-limit weights only) lets tube 3 collapse and
the run stops; the QP (any qpsolvers backend) holds every gamma inside its range with the
remaining joints. The tip rows stay hard equalities in the QP: limits that leave no joint
motion for them make it infeasible, which is reported as a clear ``NoSolutionFound``.

    python examples/qp_joint_limits.py [--backend daqp]
"""

from __future__ import annotations

import argparse

import numpy as np

import ctrqp
from ctrqp.errors import CtrqpError
from ctrqp.scene import Trajectory
from ctrqp.solvers import QP, TSGP
from ctrqp.tasks import JointLimits, Manipulability, TipPosition

DT = 0.5


def run(robot, q0, path: Trajectory, solver) -> dict:
    """The control loop; stops at the first step the controller or the robot cannot take."""
    tip = TipPosition()
    stack = [tip, JointLimits(robot, hard=True),
             Manipulability("vmi", weighted=True, gain=20.0, adaptive=2.0)]
    cfg = ctrqp.Configuration(robot, q0)
    gammas, errors, stopped = [], [], None
    for k, target in enumerate(path.points):
        tip.set_target(target)
        try:
            out = solver.solve(cfg, stack, DT)
            cfg = cfg.integrate(out.qdot, DT)
        except CtrqpError as exc:
            stopped = f"step {k}: {exc}"
            break
        gammas.append(robot.exposed_lengths(cfg.q))
        errors.append(float(np.linalg.norm(cfg.tip - target)))
    return {"gamma": np.array(gammas), "position_error": np.array(errors),
            "steps": len(errors), "stopped": stopped}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default=None, help="qpsolvers backend (default: ctrqp's)")
    args = parser.parse_args(argv)

    robot = ctrqp.paper_robot()
    q0 = robot.q_from(alpha=np.deg2rad([0.0, 40.0, -20.0]), gamma=[0.03, 0.05, 0.05])
    shape = robot.solve(q0)
    axis = shape.rotations[-1][:, 2]
    retract = Trajectory.line(shape.tip_position, shape.tip_position - 0.04 * axis, 20)
    lo, _ = robot.gamma_limits
    results = {}
    for solver in (TSGP(), QP(args.backend)):
        rec = run(robot, q0, retract, solver)
        results[solver.name] = rec
        print(f"{solver.name:12s} steps {rec['steps']:2d}/{len(retract)}  min gamma "
              f"{np.round(rec['gamma'].min(axis=0) * 1e3, 2).tolist()} mm (limit "
              f"{lo[0] * 1e3:.0f})  final error {rec['position_error'][-1] * 1e3:.2f} mm")
        if rec["stopped"]:
            print("   stopped at", rec["stopped"])
    return results


if __name__ == "__main__":
    main()
