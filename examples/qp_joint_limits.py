"""Hard joint limits: a tip path that drives a tube to its limit, with every controller.

The tip is pulled back 40 mm along its own axis, which drives the exposed length of tube 1 to
its 10 mm lower limit halfway; from there the other tubes must take over. Every controller
keeps every exposed length inside its limits -- the QP through the hard limits of
``JointLimits``, the limit-safe TSGP and RR by saturation -- and the example prints, per
controller (and per installed QP backend), how many targets it reached within 0.1 mm and,
for those it missed, the limits that held it back. The loop is the library's
(:func:`ctrqp.control.control_step`: the joint-space guard and, for TSGP and the QP, the step
checks; RR, the paper's baseline, has none).

    python examples/qp_joint_limits.py [--backend daqp]   # default: every installed backend
"""

from __future__ import annotations

import argparse

import numpy as np
import qpsolvers

import ctrqp
from ctrqp.control import control_step
from ctrqp.scene import Trajectory
from ctrqp.solvers import QP, RR, TSGP, Solver
from ctrqp.tasks import JointLimits, Manipulability, TipPosition

DT = 0.5
TOLERANCE = 1e-4
"""A target counts as reached when the tip ends within 0.1 mm of it."""


def run(robot, q0, path: Trajectory, solver: Solver) -> dict:
    """The control loop; per step the error and, when the target was not reached, the joint
    limits the solver held active."""
    tip = TipPosition()
    stack = [tip, JointLimits(robot), Manipulability("vmi", weighted=True, gain=20.0,
                                                     adaptive=2.0)]
    cfg = ctrqp.Configuration(robot, q0)
    errors, limits = [], []
    for target in path.points:
        tip.set_target(target)
        step = control_step(cfg, stack, solver, DT)
        cfg = step.configuration
        errors.append(float(np.linalg.norm(cfg.tip - target)))
        limits.append(sorted({a.split(":")[1] for a in step.result.active
                              if a.startswith(("joint_limits:", "joint_space:"))}))
    gamma = robot.exposed_lengths(cfg.q)
    return {"errors": np.array(errors), "limits": limits, "gamma": gamma}


def report(name: str, rec: dict, robot) -> str:
    reached = rec["errors"] <= TOLERANCE
    missed = np.flatnonzero(~reached)
    lo, _ = robot.gamma_limits
    line = (f"{name:16s} reached {reached.sum():2d}/{len(reached)} targets within "
            f"{TOLERANCE * 1e3:.1f} mm; final gamma {np.round(rec['gamma'] * 1e3, 2).tolist()} "
            f"mm (limits >= {lo[0] * 1e3:.0f} mm)")
    if missed.size:
        held = sorted({nm for k in missed for nm in rec["limits"][k]})
        line += (f"\n{'':16s} steps {missed.tolist()} are out of reach, held by "
                 f"{', '.join(held) or 'no limit (a nonlinearity)'}; final error "
                 f"{rec['errors'][-1] * 1e3:.2f} mm")
    return line


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default=None, help="one qpsolvers backend (default: all)")
    args = parser.parse_args(argv)

    robot = ctrqp.paper_robot()
    q0 = robot.q_from(alpha=np.deg2rad([0.0, 40.0, -20.0]), gamma=[0.03, 0.05, 0.05])
    shape = robot.solve(q0)
    axis = shape.rotations[-1][:, 2]
    retract = Trajectory.line(shape.tip_position, shape.tip_position - 0.04 * axis, 20)
    backends = [args.backend] if args.backend else list(qpsolvers.available_solvers)
    solvers: list[Solver] = [TSGP(), RR(), *(QP(b) for b in backends)]
    results = {}
    for solver in solvers:
        results[solver.name] = rec = run(robot, q0, retract, solver)
        print(report(solver.name, rec, robot))
    return results


if __name__ == "__main__":
    main()
