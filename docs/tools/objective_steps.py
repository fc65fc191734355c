"""One-step study of the body-VMI objective of the obstacle scenario.

Usage (from the repository root, in the project's environment)::

    python docs/tools/objective_steps.py [--tier mild|broad] [--seed S] [--cases N]

For the first ``N`` obstacle cases of ``ctrqp bench scenarios`` (same draw), TSGP runs the
case; from every configuration of the run where the avoidance rows are active, its next TSGP
step is taken three times: without the body-VMI objective, with its gradient including
``d rho / dq`` and the closest point's slide ``ds / dq`` (the default), and with ``rho`` and
``s`` frozen (eq. grad_mu as the paper writes it). It prints, per gradient, the fraction of
steps whose recorded index (the closest-point oriented VMI after the step) ends above the
step without the objective, and the median gain.
"""

from __future__ import annotations

import argparse

import numpy as np

from ctrqp.bench.scenarios import draw
from ctrqp.configuration import Configuration, body_point
from ctrqp.control import control_step, retarget
from ctrqp.errors import CtrqpError
from ctrqp.manipulability import oriented_vmi
from ctrqp.scenario import Scenario
from ctrqp.tasks import Manipulability, ObstacleAvoidance

VARIANTS = ("none", "moving", "frozen")
"""No objective; ``direction_derivative=True``; ``direction_derivative=False``."""


def recorded_index(cfg: Configuration, obstacle: ObstacleAvoidance) -> float:
    """The closest-point oriented VMI that the runs record (``oriented_vmi``)."""
    c = obstacle.closest(cfg.shape)
    if not np.any(c.rho):
        return 0.0
    return oriented_vmi(body_point(cfg.kinematics(points=[c.s]), c.s).Jp, c.rho).value


def step_index(scn: Scenario, q: np.ndarray, target: np.ndarray, variant: str) -> float:
    """The recorded index after one TSGP step from ``q`` towards ``target``."""
    spec = scn.controller("tsgp")
    stack = scn.build_stack(spec)
    body = next(t for t in stack if isinstance(t, Manipulability))
    body.direction_derivative = variant == "moving"
    if variant == "none":
        stack = [t for t in stack if t is not body]
    obstacle = next(t for t in stack if isinstance(t, ObstacleAvoidance))
    retarget(stack, target)
    step = control_step(Configuration(scn.robot, q, scn.wrench), stack, spec.make(), scn.dt)
    return recorded_index(step.configuration, obstacle)


def study(tier: str, seed: int, cases: int) -> dict[str, list[float]]:
    """Per variant with an objective: the index gain over the step without it, per step."""
    gains: dict[str, list[float]] = {"moving": [], "frozen": []}
    for case in range(cases):
        scn, _ = draw("obstacle", tier, seed, case)
        run = scn.run("tsgp", raise_on_failure=False)
        qs = run.arrays["q"]
        points = scn.trajectory.points
        obstacle = next(t for t in scn.build_stack("tsgp") if isinstance(t, ObstacleAvoidance))
        for k in range(min(len(qs), len(points)) - 1):
            try:  # the objective acts from here only where the avoidance is active
                if not obstacle.closest(Configuration(scn.robot, qs[k], scn.wrench).shape).active:
                    continue
            except CtrqpError:
                continue
            try:
                after = {v: step_index(scn, qs[k], points[k + 1], v) for v in VARIANTS}
            except CtrqpError:
                continue
            for v in gains:
                gains[v].append(after[v] - after["none"])
    return gains


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tier", choices=("mild", "broad"), default="mild")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cases", type=int, default=40)
    args = parser.parse_args()
    gains = study(args.tier, args.seed, args.cases)
    n = len(gains["moving"])
    print(f"{args.tier} seed {args.seed}: {n} steps with the avoidance active")
    for v, g in gains.items():
        g_arr = np.array(g)
        print(f"  {v:7s} raises the index in {np.mean(g_arr > 0):.1%} of them, median gain "
              f"{np.median(g_arr):.2e}" if n else f"  {v}: no steps")


if __name__ == "__main__":
    main()
