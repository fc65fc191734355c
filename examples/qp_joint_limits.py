"""Hard joint limits: only the QP controller honours inequalities.

The tip is pulled back 40 mm along its own axis, which drives the exposed length of tube 1 to
its 10 mm lower limit. TSGP (soft, adaptive joint-limit weights only) lets tube 3 collapse and
the run stops; the QP (any qpsolvers backend) holds every gamma inside its range with the
remaining joints and completes. The tip rows stay hard equalities in the QP: limits that leave
no joint motion for them (e.g. tight velocity limits added with ``VelocityLimits``) make it
infeasible, which is reported as a clear ``NoSolutionFound`` at that step.

    python examples/qp_joint_limits.py [--backend daqp]
"""

from __future__ import annotations

import argparse

import numpy as np

import ctrqp
from ctrqp.simulation import Trajectory, simulate
from ctrqp.solvers import QP, TSGP
from ctrqp.tasks import JointLimits, Manipulability, TipPosition


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default=None, help="qpsolvers backend (default: ctrqp's)")
    args = parser.parse_args(argv)

    robot = ctrqp.paper_robot()
    q0 = robot.q_from(alpha=np.deg2rad([0.0, 40.0, -20.0]), gamma=[0.03, 0.05, 0.05])
    shape = robot.solve(q0)
    axis = shape.rotations[-1][:, 2]
    retract = Trajectory.line(shape.tip_position, shape.tip_position - 0.04 * axis, 20)
    stack = [TipPosition(), JointLimits(robot, hard=True),
             Manipulability("vmi", weighted=True, gain=20.0, adaptive=2.0)]

    lo, _ = robot.gamma_limits
    results = {}
    for solver in (TSGP(), QP(args.backend)):
        res = simulate(robot, q0, retract, stack, solver, controller=solver.name,
                       raise_on_failure=False)
        results[solver.name] = res
        gamma = np.array([robot.exposed_lengths(q) for q in res.q])
        print(f"{solver.name:12s} steps {res.steps:2d}/{res.steps_planned}  min gamma "
              f"{np.round(gamma.min(axis=0) * 1e3, 2).tolist()} mm (limit {lo[0] * 1e3:.0f})"
              f"  peak |beta-dot| {np.abs(res.qdot[:, 1::2]).max() * 1e3:.2f} mm/s  final "
              f"error {res.position_error[-1] * 1e3:.2f} mm")
        if res.error:
            print("   stopped:", res.error)
    return results


if __name__ == "__main__":
    main()
