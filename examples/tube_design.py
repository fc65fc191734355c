"""Compare two tube sets by their workspace: volume and mean tip VMI (batch maps, issue 13).

Design A is the paper's robot (Table 2: curvatures 20, 10, 5 1/m); design B bends its two
inner tubes less (14 and 7 1/m) and gives them 20 mm longer curved sections. Both are mapped
on the same seeded random samples of their joint spaces (base rotations uniform, exposed
lengths 10 .. 200 mm that fit the tubes), unloaded, every configuration solved cold, and
compared by the volume of the convex hull of their tips and the mean tip VMI
``sqrt(det(Jp Jp^T))`` over the converged rows::

    python examples/tube_design.py [--samples N] [--engine serial|local|dask]
"""

from __future__ import annotations

import argparse
import dataclasses

import ctrqp
import ctrqp.batch as cb
from ctrqp.batch.summary import summarize


def designs() -> dict[str, ctrqp.Robot]:
    """The two tube sets, innermost tube first."""
    a = ctrqp.paper_robot()
    inner, middle, outer = a.tubes
    b_tubes = (dataclasses.replace(inner, curvature=14.0, curved_length=0.060,
                                   straight_length=0.480),
               dataclasses.replace(middle, curvature=7.0, curved_length=0.070,
                                   straight_length=0.230),
               outer)
    return {"A (paper)": a, "B (gentler, longer curves)": ctrqp.Robot(b_tubes, name="B")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=4000, help="configurations per design")
    parser.add_argument("--engine", default="local", help="serial, local (default) or dask")
    args = parser.parse_args()
    print(f"{args.samples} random configurations per design, unloaded, seed 0:")
    for name, robot in designs().items():
        out = cb.evaluate(robot, cb.Samples(robot, args.samples, seed=0),
                          quantities=("tip", "vmi"), engine=args.engine, progress=False)
        s = summarize(out, "vmi")
        print(f"  {name:28s} workspace {s['workspace_volume_m3'] * 1e6:8.3f} cm^3, mean VMI "
              f"{s['mean_vmi']:.4g} m^3, status {s['status']}")


if __name__ == "__main__":
    main()
