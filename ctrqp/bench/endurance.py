"""Long runs (``ctrqp bench endurance``): the paper's square repeated, to show that a
controller neither drifts nor leaks.

The square of ``tasks/square.toml`` is repeated ``loops`` times (100: 10,000 steps) for each
controller asked for; per loop the benchmark reports the max position error, whether every
joint stayed in the joint space, the median step time, and the process's resident memory
(current, from ``/proc/self/statm`` where there is one, and the peak). The run records no
backbones (``keep_shapes=False``), so the record itself grows by a few hundred bytes a step.
"""

from __future__ import annotations

import resource
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ctrqp.configuration import Configuration
from ctrqp.control import control_step, retarget
from ctrqp.errors import CtrqpError
from ctrqp.recorder import Recorder, unit_direction
from ctrqp.scenario import load_scenario

__all__ = ["bench_endurance", "table"]

TASK = Path(__file__).resolve().parents[2] / "tasks" / "square.toml"


def _rss_mb() -> float:
    """Resident memory (MB): current where ``/proc`` has it, else the peak."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * resource.getpagesize() / 2**20
    except (OSError, ValueError, IndexError):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _loops(scn, controller: str, loops: int, quiet: bool) -> dict:
    """One run over the repeated square (the loop written out, to sample memory per loop)."""
    spec = scn.controller(controller)
    stack = scn.build_stack(spec)
    solver = spec.make()
    path = scn.trajectory.repeated(loops)
    n = len(scn.trajectory)
    rec = Recorder(controller=spec.name, scenario=scn.name, dt=scn.dt, q0=scn.q0,
                   trajectory=path, obstacles=(), index=scn.index,
                   index_sense=scn.index_sense,
                   compliance_direction=unit_direction(None, scn.wrench), keep_shapes=False)
    cfg = Configuration(scn.robot, scn.q0, scn.wrench)
    rec.start_at(cfg)
    rss, stopped = [], None
    for k, target in enumerate(tqdm(path.points, desc=f"endurance {controller}",
                                    disable=quiet)):
        t0 = time.perf_counter()
        try:
            retarget(stack, target)
            step = control_step(cfg, stack, solver, scn.dt)
        except CtrqpError as exc:
            stopped = f"step {k}: {exc}"
            break
        cfg = step.configuration
        rec.record(cfg, step.result, step.qdot, step.guard, target, stack, t0)
        if (k + 1) % n == 0:
            rss.append(_rss_mb())
    res = rec.finish(stopped, None)
    rows = []
    for loop in range(len(rss)):
        part = slice(loop * n, (loop + 1) * n)
        rows.append({"loop": loop, "max_error": float(np.max(res.position_error[part])),
                     "inside": all(_inside(scn.robot, q) for q in res.q[part]),
                     "step_ms": float(np.median(res.step_time[part])) * 1e3,
                     "rss_mb": rss[loop]})
    return {"loops": rows, "completed": stopped is None, "stopped": stopped,
            "guard_events": int(np.count_nonzero(res.guard < 1.0))}


def _inside(robot, q) -> bool:
    try:
        robot.check_q(q, strict=True)
        return True
    except ValueError:
        return False


def bench_endurance(loops: int = 100, controllers: tuple[str, ...] = ("tsgp", "qp"),
                    quiet: bool = False) -> dict:
    """The square repeated ``loops`` times per controller, in one run."""
    scn = load_scenario(TASK)
    t0 = time.perf_counter()
    runs = {c: _loops(scn, c, loops, quiet) for c in controllers}
    return {"loops": loops, "steps_per_loop": len(scn.trajectory), "controllers": runs,
            "wall_s": time.perf_counter() - t0}


def table(result: dict) -> str:
    """A summary line per controller and the per-loop extremes."""
    lines = [f"ctrqp bench endurance: the square x {result['loops']} "
             f"({result['loops'] * result['steps_per_loop']} steps per controller), wall "
             f"{result['wall_s']:.0f} s"]
    for c, run in result["controllers"].items():
        rows = run["loops"]
        errs = [r["max_error"] for r in rows if r["max_error"] is not None]
        steps = [r["step_ms"] for r in rows if r["step_ms"] is not None]
        rss = [r["rss_mb"] for r in rows]
        lines.append(
            f"{c:<6} loops completed {len(rows)}/{result['loops']}, joints inside "
            f"{'every step' if all(r['inside'] for r in rows) else 'NOT always'}, guard events "
            f"{run['guard_events']}; max error per loop: worst {1e3 * max(errs):.4f} mm, "
            f"first {1e3 * errs[0]:.4f}, last {1e3 * errs[-1]:.4f}; median step "
            f"{steps[0]:.2f} ms (first loop) / {steps[-1]:.2f} ms (last); memory "
            f"{rss[0]:.0f} MB -> {rss[-1]:.0f} MB")
        if run["stopped"]:
            lines.append(f"       stopped at {run['stopped']}")
    return "\n".join(lines)
