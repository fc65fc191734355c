"""QP backends on hard problems (``ctrqp bench qp``): do they finish, and do they agree?

Random control steps of the paper robot whose inequalities are active: a configuration with
one exposed length within 0.5 mm of a limit, a tip target 1..3 mm away, the adaptive
joint-limit weight and hard limits, an obstacle inequality at the body point closest to a
small cloud 1..4 mm beside the backbone, and one or two joints limited to a random 30..90 %
of the speed the unconstrained step would give them. Each problem is solved by every
installed backend through :class:`ctrqp.solvers.QP` (its settings, polishing and feasibility
check); an elastic LP (:mod:`ctrqp.solvers.diagnose`) decides independently whether the
problem is feasible. Reported per backend: failures on feasible problems, the largest
disagreement with the median answer of the backends (relative), the largest constraint
violation of an answer, and the median time of the backend call.
"""

from __future__ import annotations

import time

import numpy as np
import qpsolvers
from tqdm import tqdm

from ctrqp.configuration import Configuration
from ctrqp.errors import CtrqpError
from ctrqp.robot import paper_robot
from ctrqp.solvers import QP, TSGP, build_problem
from ctrqp.solvers.diagnose import conflict
from ctrqp.tasks import (
    JointLimits,
    Manipulability,
    ObstacleAvoidance,
    Task,
    TipPosition,
    VelocityLimits,
    stack_kinematics,
)

__all__ = ["bench_qp", "table"]

DT = 0.5


def _case(robot, rng: np.random.Generator) -> tuple[Configuration, list[Task]] | None:
    q = robot.random_q(rng, gamma_range=(0.02, 0.15))
    lo, hi = robot.gamma_bounds
    gamma = robot.exposed_lengths(q)
    i = int(rng.integers(robot.n))
    gamma[i] = (lo[i] + rng.uniform(2e-4, 5e-4)) if rng.random() < 0.5 else (
        min(hi[i], 0.15) - rng.uniform(2e-4, 5e-4))
    try:
        cfg = Configuration(robot, robot.q_from(q[0::2], gamma, strict=True))
    except CtrqpError:
        return None
    direction = rng.normal(size=3)
    target = cfg.tip + rng.uniform(1e-3, 3e-3) * direction / np.linalg.norm(direction)
    j = int(rng.integers(len(cfg.shape.s) // 3, len(cfg.shape.s)))
    t = cfg.shape.rotations[j][:, 2]
    side = np.cross(t, rng.normal(size=3))
    side /= np.linalg.norm(side)
    cloud = cfg.shape.positions[j] + rng.uniform(1e-3, 4e-3) * side + 3e-4 * rng.normal(
        size=(12, 3))
    obstacle = ObstacleAvoidance(cloud, threshold=0.01, speed=0.0, mode="inequality")
    stack: list[Task] = [TipPosition(target), JointLimits(robot),
                         Manipulability("vmi", gain=2.0, adaptive=True, weighted=True),
                         obstacle]
    free = np.abs(TSGP(limits=False).solve(cfg, stack, DT).qdot)
    limits = np.full(robot.dof, np.inf)
    cut = rng.choice(robot.dof, size=int(rng.integers(1, 3)), replace=False)
    limits[cut] = np.maximum(free[cut] * rng.uniform(0.3, 0.9, cut.size), 1e-6)
    return cfg, [*stack, VelocityLimits(limits=limits)]


def bench_qp(samples: int = 200, seed: int = 0, quiet: bool = False,
             backends: list[str] | None = None) -> dict:
    """Solve ``samples`` hard problems with each backend; a JSON-ready dict."""
    names = list(qpsolvers.available_solvers if backends is None else backends)
    robot = paper_robot()
    rng = np.random.default_rng(seed)
    rows: list[dict] = []
    bar = tqdm(total=samples, desc="bench qp", disable=quiet)
    while len(rows) < samples:
        case = _case(robot, rng)
        if case is None:
            continue
        cfg, stack = case
        problem = build_problem(stack_kinematics(cfg, stack), stack, DT)
        feasible = conflict(problem).feasible
        answers: dict[str, dict] = {}
        row = {"feasible": feasible, "answers": answers}
        for name in names:
            t0 = time.perf_counter()
            try:
                out = QP(name).solve(cfg, stack, DT)
            except CtrqpError as exc:
                answers[name] = {"ok": False, "error": str(exc)[:300],
                                 "seconds": time.perf_counter() - t0}
                continue
            violation = max([0.0, *(-s for s in _slacks(out.problem, out.qdot))])
            answers[name] = {"ok": True, "qdot": out.qdot.tolist(),
                             "seconds": out.backend_time, "violation": violation,
                             "active": len(out.active)}
        rows.append(row)
        bar.update(1)
    bar.close()
    return {"samples": samples, "seed": seed, "backends": names, "rows": rows,
            "summary": _summary(rows, names)}


def _slacks(problem, qdot) -> list[float]:
    parts = []
    if problem.G.shape[0]:
        parts += list(problem.h - problem.G @ qdot)
    for bound, sign in ((problem.ub, 1.0), (problem.lb, -1.0)):
        if bound is not None:
            k = np.isfinite(bound)
            parts += list(sign * (bound[k] - qdot[k]))
    if problem.A.shape[0]:
        parts += list(-np.abs(problem.A @ qdot - problem.b))
    return parts


def _summary(rows: list[dict], names: list[str]) -> dict:
    out: dict = {}
    for name in names:
        fails = sum(r["feasible"] and not r["answers"][name]["ok"] for r in rows)
        dis, vio, times = [0.0], [0.0], []
        for r in rows:
            ans = r["answers"][name]
            if not ans["ok"]:
                continue
            others = [np.array(a["qdot"]) for k, a in r["answers"].items() if a["ok"]]
            ref = np.median(np.array(others), axis=0)
            x = np.array(ans["qdot"])
            dis.append(float(np.linalg.norm(x - ref)) / max(float(np.linalg.norm(ref)), 1e-12))
            vio.append(ans["violation"])
            times.append(ans["seconds"])
        out[name] = {"failures_on_feasible": fails, "max_disagreement": max(dis),
                     "max_violation": max(vio),
                     "median_ms": 1e3 * float(np.median(times)) if times else None}
    out["feasible"] = sum(r["feasible"] for r in rows)
    out["active_rows_median"] = float(np.median([a["active"] for r in rows
                                                 for a in r["answers"].values() if a["ok"]]))
    return out


def table(result: dict) -> str:
    """The backend table."""
    s = result["summary"]
    lines = [f"ctrqp bench qp: {result['samples']} problems (seed {result['seed']}), "
             f"{s['feasible']} feasible by an elastic LP, median "
             f"{s['active_rows_median']:.0f} active rows (equalities included)",
             f"{'backend':<10}{'fails':>7}{'max disagreement':>18}{'max violation':>15}"
             f"{'median ms':>11}"]
    for name in result["backends"]:
        r = s[name]
        ms = "-" if r["median_ms"] is None else f"{r['median_ms']:.3f}"
        lines.append(f"{name:<10}{r['failures_on_feasible']:>7}{r['max_disagreement']:>18.2e}"
                     f"{r['max_violation']:>15.2e}{ms:>11}")
    return "\n".join(lines)


def bench_levels(samples: int = 100, seed: int = 0, backend: str | None = None) -> dict:
    """The cost of soft and prioritised stacks against the plain QP, interleaved on the same
    configurations: the plain stack (hard tip rows, joint limits, weighted VMI), the same with
    soft tip rows, and with a second level (a body point held still at level 1); median ms of
    the solver call (problem assembly, gains, every level's QP)."""
    from ctrqp.tasks import BodyVelocity

    robot = paper_robot()
    rng = np.random.default_rng(seed)
    solver = QP(backend)
    times: dict[str, list[float]] = {"plain": [], "soft": [], "two levels": []}
    done = 0
    while done < samples:
        q = robot.random_q(rng, gamma_range=(0.03, 0.15))
        try:
            cfg = Configuration(robot, q)
        except CtrqpError:
            continue
        target = cfg.tip + 1e-3 * rng.normal(size=3)
        s = 0.5 * cfg.shape.length
        stacks = {
            "plain": [TipPosition(target), JointLimits(robot),
                      Manipulability("vmi", gain=2.0, adaptive=True, weighted=True)],
            "soft": [TipPosition(target, soft=True, cost=10.0), JointLimits(robot),
                     Manipulability("vmi", gain=2.0, adaptive=True, weighted=True)],
            "two levels": [TipPosition(target), JointLimits(robot),
                           BodyVelocity(s, [0.0, 0.0, 0.0], priority=1),
                           Manipulability("vmi", gain=2.0, adaptive=True, weighted=True)],
        }
        for stack in stacks.values():  # the kinematics once per configuration, untimed
            stack_kinematics(cfg, stack)
        try:
            for name, stack in stacks.items():
                t0 = time.perf_counter()
                solver.solve(cfg, stack, DT)
                times[name].append(time.perf_counter() - t0)
        except CtrqpError:
            continue
        done += 1
    return {"samples": samples, "seed": seed, "backend": solver.name,
            "median_ms": {k: 1e3 * float(np.median(v)) for k, v in times.items()}}
