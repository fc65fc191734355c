"""How far the closest-point distance of the obstacle queries is from a fine search.

Usage (from the repository root, in the project's environment)::

    python docs/tools/distance_queries.py [--cases N] [--every K]

On every ``K``-th configuration of RR's runs of the first ``N`` mild obstacle cases of
``ctrqp bench scenarios`` (seed 0) within 10 mm of the cube, the distance from the backbone
to the cube's cloud is taken three ways: on the densified backbone alone (``DENSIFY`` points
per integrator interval), as the obstacle task's contact (that minimum refined to
``REFINE_SPACING``), and on a backbone densified 64 times (the reference). It prints how
much the first two exceed the reference (median, p95, max).
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial import cKDTree

from ctrqp.bench.scenarios import draw
from ctrqp.configuration import Configuration
from ctrqp.scene.queries import densified
from ctrqp.tasks import ObstacleAvoidance

REFERENCE = 64
"""Points per integrator interval of the reference search."""


def cloud_distance(tree, shape, factor: int) -> float:
    """The smallest backbone-cloud distance on the backbone densified ``factor`` times."""
    s, P, _ = densified(shape, factor)
    return float(np.min(tree.query(P[s > 0.0])[0]))


def excess(cases: int, every: int) -> dict[str, np.ndarray]:
    """Per configuration: how far each query's distance exceeds the reference (m)."""
    out: dict[str, list[float]] = {"densified": [], "refined": []}
    for case in range(cases):
        scn, _ = draw("obstacle", "mild", 0, case)
        run = scn.run("rr", raise_on_failure=False)
        task = next(t for t in scn.build_stack("rr") if isinstance(t, ObstacleAvoidance))
        tree = cKDTree(task.obstacles)
        for q in run.arrays["q"][::every]:
            shape = Configuration(scn.robot, q, scn.wrench).shape
            ref = cloud_distance(tree, shape, REFERENCE)
            if ref < 0.01:
                out["densified"].append(cloud_distance(tree, shape, 4) - ref)
                out["refined"].append(task.closest(shape).distance - ref)
    return {k: np.array(v) for k, v in out.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=20)
    parser.add_argument("--every", type=int, default=3)
    args = parser.parse_args()
    for name, e in excess(args.cases, args.every).items():
        p50, p95, top = 1e3 * np.percentile(e, [50, 95, 100])
        print(f"{name:10s} {len(e)} configurations: over by median {p50:.4f} mm, p95 {p95:.4f}"
              f" mm, max {top:.4f} mm")


if __name__ == "__main__":
    main()
