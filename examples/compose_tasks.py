"""Compose a task stack in Python (no task file) and compare RR with TSGP.

Scenario 1 of the paper by hand: the tip goes round a 30 mm square; TSGP climbs the
joint-limit weighted tip VMI in the null space of the tracking rows.

    python examples/compose_tasks.py [--rrd square.rrd] [--plot square.png]
"""

from __future__ import annotations

import argparse

import numpy as np

import ctrqp
from ctrqp.simulation import Trajectory, simulate
from ctrqp.solvers import RR, TSGP
from ctrqp.tasks import JointLimits, Manipulability, TipPosition


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rrd", help="write a rerun recording")
    parser.add_argument("--plot", help="write a figure")
    args = parser.parse_args(argv)

    robot = ctrqp.paper_robot()
    q0 = robot.q_from(alpha=np.deg2rad([72.0, -156.0, -157.0]), gamma=[0.110, 0.073, 0.042])
    p0 = robot.solve(q0).tip_position
    side = 0.030
    e1, e2 = np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0])  # first edge -y, then +x
    corners = [p0, p0 + side * e1, p0 + side * (e1 + e2), p0 + side * e2]
    square = Trajectory.polyline(corners, points_per_segment=25, closed=True)

    def stack(with_vmi: bool):
        tasks = [TipPosition(gain=1.0), JointLimits(robot)]
        if with_vmi:  # adaptive gain: null-space motion = 2 x the tracking motion (W-norm)
            tasks.append(Manipulability("vmi", weighted=True, gain=20.0, adaptive=2.0))
        return tasks

    results = {
        "rr": simulate(robot, q0, square, stack(False), RR(), controller="rr",
                       scenario="square (python)"),
        "tsgp": simulate(robot, q0, square, stack(True), TSGP(), controller="tsgp",
                         scenario="square (python)"),
    }
    for name, res in results.items():
        m = res.metrics()
        print(f"{name:5s} max error {m['max_position_error'] * 1e3:7.3f} mm   weighted VMI "
              f"min {m['min_index']:.2e} mean {m['mean_index']:.2e}   peak |q-dot| "
              f"{m['peak_joint_speed']:.3f}")
    if args.rrd:
        from ctrqp.logging import record

        print("wrote", record(results, args.rrd))
    if args.plot:
        from ctrqp.plotting import plot_comparison, save_figure

        print("wrote", save_figure(plot_comparison(results), args.plot))
    return results


if __name__ == "__main__":
    main()
