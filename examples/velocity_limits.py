"""Joint velocity limits on a case of ``ctrqp bench scenarios``.

The shipped task files carry no velocity limits, so nothing bounds the joint speeds a plan
asks for: in obstacle case 8 (tier mild, seed 0) TSGP's re-plans slide along a kink of the
forward map with the avoidance rows active, six rows for six joints, and tube 1 turns by
2.6 rad in one 0.5 s interval. A robot has actuator limits: this reruns a case with the
controllers given as drawn and with :class:`ctrqp.tasks.VelocityLimits` added to every
controller's stack (the limit-safe TSGP and RR and the QP honour them as bounds), and prints
each run's steps, largest position error, peak joint speeds, smallest clearance and mean
index, and why a run stopped. A QP with the paper's hard avoidance rows may find no solution
within the limits (the sideways row asks for a fixed speed), and says so; TSGP scales its
task instead, and the barrier QP has no such row.

    python examples/velocity_limits.py [--case obstacle:mild:0:8] [--rotation 0.5]
                                       [--translation 0.005] [--controllers tsgp,qp,qp-barrier]
"""

from __future__ import annotations

import argparse
import dataclasses

from ctrqp.bench.cases import case as bench_case
from ctrqp.scenario.model import Scenario, TaskSpec
from ctrqp.tasks import VelocityLimits


def limited(scn: Scenario, rotation: float, translation: float) -> Scenario:
    """``scn`` with joint velocity limits (rad/s, m/s) in every controller's stack."""
    spec = TaskSpec(kind="velocity_limits", cls=VelocityLimits,
                    options={"rotation": rotation, "translation": translation},
                    controllers=None, key="velocity_limits", name="velocity_limits")
    return dataclasses.replace(scn, tasks=[*scn.tasks, spec])


def run(case: str, rotation: float, translation: float,
        controllers: tuple[str, ...] = ("tsgp", "qp", "qp-barrier")) -> list[dict]:
    """Every controller on ``case`` (``SCENARIO:TIER:SEED:N``; ``qp-barrier`` for cases with
    obstacles) as drawn and with the limits: ``{"stack", "controller", "result", "metrics"}``
    rows."""
    scn = bench_case(case)
    rows = []
    for label, s in (("as drawn", scn),
                     ("with limits", limited(scn, rotation, translation))):
        for c in controllers:
            result = s.run(c, raise_on_failure=False)
            rows.append({"stack": label, "controller": c, "result": result,
                         "metrics": result.metrics()})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", default="obstacle:mild:0:8")
    parser.add_argument("--rotation", type=float, default=0.5, help="rad/s")
    parser.add_argument("--translation", type=float, default=0.005, help="m/s")
    parser.add_argument("--controllers", default="tsgp,qp,qp-barrier")
    args = parser.parse_args()
    rows = run(args.case, args.rotation, args.translation, tuple(args.controllers.split(",")))
    print(f"{args.case}; limits {args.rotation} rad/s, {args.translation * 1e3:g} mm/s")
    print(f"{'stack':<12}{'controller':<11}{'steps':>7}{'max err mm':>11}{'peak w rad/s':>13}"
          f"{'peak v mm/s':>12}{'min dist mm':>12}{'mean index':>12}")
    for r in rows:
        m, res = r["metrics"], r["result"]
        dist = m["min_obstacle_distance"]
        print(f"{r['stack']:<12}{r['controller']:<11}{f'{res.steps}/{res.steps_planned}':>7}"
              f"{m['max_position_error'] * 1e3:>11.3f}{m['peak_rotation_speed']:>13.3f}"
              f"{m['peak_translation_speed'] * 1e3:>12.3f}"
              f"{'-' if dist is None else f'{dist * 1e3:.2f}':>12}{m['mean_index']:>12.5g}")
    for r in rows:
        if r["result"].error:
            print(f"{r['stack']}, {r['controller']} stopped: {r['result'].error}")


if __name__ == "__main__":
    main()
