"""Where a warm start's chord iterations give up, Newton from the start or from their best iterate.

Usage (from the repository root, in the project's environment)::

    python docs/tools/chord_fallback.py [--samples N] [--seed S]

On the honest warm starts of ``ctrqp bench fk`` (same draw: a configuration and the solved
neighbour one control step away), runs the chord (Broyden) iterations of stage 0 of the
shooting solver. Where they give up, it runs damped Newton twice: from the neighbour's
``y_u(0)`` (the solver before 0.2's change) and from the chord's iterate of least residual
(the solver now). It prints each case and the totals: Newton iterations, convergence and
whether both reached the same equilibrium.
"""

from __future__ import annotations

import argparse

import numpy as np

import ctrqp
from ctrqp.bench.sets import honest_cases
from ctrqp.mechanics import core
from ctrqp.mechanics.stages import CHORD_ITER, MAX_ITER, TOLERANCE


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    robot = ctrqp.paper_robot()
    tp, ms = robot.tube_table, robot.max_step
    cases = honest_cases(robot, args.samples, args.seed)
    gave_up = same = 0
    iterations = {"start": 0, "best": 0}
    converged = {"start": 0, "best": 0}
    for k, case in enumerate(cases):
        prev = robot.solve(case.previous, case.wrench)
        yu, res, its, _, _, ok = core.chord(tp, case.q, case.wrench, prev.y_u0,
                                            prev.chord_matrix, ms, TOLERANCE, CHORD_ITER)
        if ok:
            continue
        gave_up += 1
        out = {}
        for name, start in (("start", prev.y_u0), ("best", yu)):
            out[name] = core.newton(tp, case.q, case.wrench, start, ms, TOLERANCE, MAX_ITER, 20)
            iterations[name] += out[name][2]
            converged[name] += bool(out[name][6])
        both = out["start"][6] and out["best"][6]
        agree = bool(both and np.max(np.abs(out["start"][0] - out["best"][0])) < 1e-6)
        same += agree
        status = {name: "ok" if r[6] else "failed" for name, r in out.items()}
        print(f"case {k:3d}: chord gave up at residual {res:.2e} after {its} iteration(s); "
              f"Newton from the start {out['start'][2]} its ({status['start']}), from the best "
              f"iterate {out['best'][2]} its ({status['best']}), same equilibrium {agree}")
    print(f"{gave_up} of {len(cases)} warm starts gave up the chord iterations; Newton "
          f"iterations from the start {iterations['start']}, from the best iterate "
          f"{iterations['best']}; converged {converged['start']} / {converged['best']}; "
          f"the same equilibrium in {same}")


if __name__ == "__main__":
    main()
