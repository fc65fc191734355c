"""Randomized scenario benchmark (``ctrqp bench scenarios``): the shipped task files on cases
nobody tuned.

Each case is a perturbed copy of a shipped scenario (``tasks/square.toml``,
``obstacle.toml``, ``load.toml``), run with every controller the file lists, from the same
start. Tiers:

``mild``
    start rotations +-15 deg and exposed lengths +-5 mm around the file's; the path (and an
    obstacle with it) rotated about the start tip by up to 30 deg about a random axis and
    scaled by 0.8 .. 1.2; the obstacle shifted by up to 2 mm and resized by 0.8 .. 1.2; the
    load turned by up to 30 deg and scaled by 0.5 .. 1.5;
``broad``
    random starts in the joint space (exposed lengths 20 .. 150 mm, any rotations), the path
    in a uniformly random orientation scaled by 0.5 .. 1.5, the obstacle turned with it and
    shifted by up to 5 mm, the load in a random direction with 0 .. 0.25 N.

Scenarios with obstacles get one more controller, ``qp-barrier``: the QP with the obstacle
task as a barrier instead of the paper's rows (:func:`with_barrier`).

A drawn case is kept only if it is valid: the start has an equilibrium and lies in the joint
space, every target is within reach, the start backbone is clear of the obstacles (drawing
again otherwise; the number of draws is reported). A case is *feasible* when some controller
completes it with a max position error within :data:`FEASIBLE_ERROR`. The paper's metric per
scenario (:data:`PAPER_METRIC`) decides who *wins* a case. The goal fractions compare TSGP
with RR on the feasible cases; ``index_at_least_rr_where_rr_tracks`` restricts the index
comparison to the cases where RR itself stays within :data:`FEASIBLE_ERROR` (elsewhere RR's
index is that of configurations off the path); the summary lists, per goal, the cases TSGP
misses (their numbers: :func:`draw` rebuilds one, ``ctrqp compare --case
SCENARIO:TIER:SEED:N`` reruns it with figures and recordings). Cases are drawn from
``numpy.random.default_rng((seed, scenario, case))``, so the benchmark is deterministic for a
seed, whatever the number of worker processes.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from ctrqp.errors import CtrqpError
from ctrqp.scenario import ControllerSpec, Scenario, TaskSpec, load_scenario
from ctrqp.scene import Cuboid, PointCloud, Trajectory, clearance

__all__ = ["FEASIBLE_ERROR", "PAPER_METRIC", "SCENARIOS", "TIERS", "bench_scenarios", "draw",
           "perturbed", "summarise"]

TASKS = Path(__file__).resolve().parents[2] / "tasks"
SCENARIOS = ("square", "obstacle", "load")
TIERS = ("mild", "broad")
FEASIBLE_ERROR = 5e-3
"""A case is feasible when some controller tracks it within this max error (m)."""

PAPER_METRIC = {"square": ("mean_index", "max"), "obstacle": ("min_distance", "max"),
                "load": ("final_error", "min")}
"""The metric of the paper's claim per scenario: a higher mean weighted tip VMI (scenario 1),
a larger clearance to the obstacle (scenario 2), a lower final error under load (3)."""


def _rotation(rng: np.random.Generator, max_angle: float | None) -> np.ndarray:
    if max_angle is None:
        return Rotation.random(random_state=rng.integers(2**31)).as_matrix()
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return Rotation.from_rotvec(axis * rng.uniform(0.0, max_angle)).as_matrix()


def _start(scn: Scenario, rng: np.random.Generator, tier: str) -> np.ndarray:
    robot = scn.robot
    if tier == "broad":
        return robot.random_q(rng, gamma_range=(0.02, 0.15))
    alpha = scn.q0[0::2] + np.deg2rad(rng.uniform(-15.0, 15.0, robot.n))
    gamma = robot.exposed_lengths(scn.q0) + rng.uniform(-5e-3, 5e-3, robot.n)
    lo, hi = robot.gamma_bounds
    return robot.q_from(alpha, np.clip(gamma, lo + 1e-3, hi - 1e-3), strict=True)


def _obstacle(o, tip_old, tip_new, R, shift, size):
    if isinstance(o, Cuboid):
        return Cuboid(tip_new + R @ (o.center - tip_old) + shift, o.size * size, o.spacing)
    return PointCloud(tip_new + (o.points - tip_old) @ R.T + shift)


def _load(wrench: np.ndarray, rng: np.random.Generator, mild: bool) -> np.ndarray:
    """The perturbed tip wrench: the force turned and rescaled (see the module notes); an
    unloaded file stays unloaded (and draws nothing)."""
    out = wrench.copy()
    if np.any(out[:3]):
        turn = _rotation(rng, np.deg2rad(30.0) if mild else None)
        magnitude = (np.linalg.norm(out[:3]) * rng.uniform(0.5, 1.5) if mild
                     else rng.uniform(0.0, 0.25))
        out[:3] = magnitude * turn @ out[:3] / np.linalg.norm(out[:3])
    return out


def perturbed(scn: Scenario, rng: np.random.Generator, tier: str) -> Scenario | None:
    """A perturbed copy of ``scn`` (see the module notes), or ``None`` if the draw is not a
    valid case. The path and the obstacles are placed relative to the start tip under the
    case's own (perturbed) load, as the task file places them relative to its loaded tip."""
    mild = tier == "mild"
    try:
        q0 = _start(scn, rng, tier)
        shape = scn.robot.solve(q0, scn.wrench)
        wrench = _load(scn.wrench, rng, mild)
        if np.any(wrench != scn.wrench):
            shape = scn.robot.solve(q0, wrench)
    except CtrqpError:
        return None
    tip0 = shape.tip_position
    R = _rotation(rng, np.deg2rad(30.0) if mild else None)
    size = rng.uniform(0.8, 1.2) if mild else rng.uniform(0.5, 1.5)
    points = tip0 + size * (scn.trajectory.points - scn.tip0) @ R.T
    trajectory = Trajectory(points, scn.trajectory.corners, scn.trajectory.name)
    reach = float(np.sum(scn.robot.gamma_bounds[1]))
    if np.any(np.linalg.norm(points, axis=1) > reach):
        return None
    shift_max = 2e-3 if mild else 5e-3
    obstacles = []
    for o in scn.obstacles:
        shift = rng.normal(size=3)
        shift *= shift_max * rng.uniform() ** (1 / 3) / np.linalg.norm(shift)
        obstacles.append(_obstacle(o, scn.tip0, tip0, R, shift,
                                   rng.uniform(0.8, 1.2) if mild else 1.0))
    if obstacles and clearance(shape, obstacles)[0] <= 0.0:
        return None
    return dataclasses.replace(scn, q0=q0, trajectory=trajectory, obstacles=tuple(obstacles),
                               wrench=wrench, tip0=tip0)


def with_barrier(scn: Scenario) -> Scenario:
    """``scn`` with one more controller, ``qp-barrier``: the QP with the obstacle task as a
    barrier (:class:`ctrqp.tasks.ObstacleAvoidance`, ``mode="barrier"``, 3 points, 0.5 mm
    safety distance) instead of the paper's rows."""
    names = tuple(c.name for c in scn.controllers)
    tasks = []
    for spec in scn.tasks:
        if spec.kind == "obstacle_avoidance":
            tasks.append(dataclasses.replace(spec, controllers=spec.controllers or names))
            tasks.append(TaskSpec(kind=spec.kind, cls=spec.cls, key=spec.key + "(barrier)",
                                  name="barrier", controllers=("qp-barrier",),
                                  options={**spec.options, "mode": "barrier", "count": 3,
                                           "safety_distance": 5e-4, "name": "barrier"}))
        else:
            tasks.append(spec)
    barrier = ControllerSpec(name="qp-barrier", kind="qp", backend="", options={})
    return dataclasses.replace(scn, tasks=tuple(tasks), controllers=(*scn.controllers, barrier))


def draw(name: str, tier: str, seed: int, case: int) -> tuple[Scenario, int]:
    """Case ``case`` of scenario ``name`` at ``tier`` for ``seed`` (the benchmark's own draw)
    and how many draws it took."""
    base = load_scenario(TASKS / f"{name}.toml")
    if base.obstacles:
        base = with_barrier(base)
    rng = np.random.default_rng((seed, SCENARIOS.index(name), TIERS.index(tier), case))
    for draws in range(1, 1001):
        scn = perturbed(base, rng, tier)
        if scn is not None:
            where = f"{scn.source}, bench scenarios case {case} ({tier}, seed {seed})"
            return dataclasses.replace(scn, source=where), draws
    raise CtrqpError(f"no valid {tier} case of {name} in 1000 draws")


def _case(args) -> dict:
    """Run one case with every controller of its file; a JSON-ready record."""
    name, tier, seed, case = args
    scn, draws = draw(name, tier, seed, case)
    record: dict = {"scenario": name, "tier": tier, "seed": seed, "case": case,
                    "draws": draws, "q0": scn.q0.tolist(), "controllers": {}}
    for c in scn.controllers:
        t0 = time.perf_counter()
        res = scn.run(c, raise_on_failure=False)
        m = res.metrics()
        record["controllers"][c.name] = {
            "completed": res.completed, "error": res.error,
            "joint_space_stop": bool(res.error and "joint space" in res.error),
            "guard_events": m["guard_events"], "max_error": m["max_position_error"],
            "final_error": m["final_position_error"], "mean_index": m["mean_index"],
            "min_index": m["min_index"], "min_distance": m["min_obstacle_distance"],
            "peak_rotation_speed": m["peak_rotation_speed"],
            "peak_translation_speed": m["peak_translation_speed"],
            "seconds": time.perf_counter() - t0}
    return record


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)


def _tracks(run: dict) -> bool:
    """Whether a run completed within :data:`FEASIBLE_ERROR` of its path."""
    return run["completed"] and _finite(run["max_error"]) and run["max_error"] <= FEASIBLE_ERROR


def _feasible(record: dict) -> bool:
    return any(_tracks(r) for r in record["controllers"].values())


def _winner(record: dict) -> str | None:
    key, sense = PAPER_METRIC[record["scenario"]]
    vals = {c: r[key] for c, r in record["controllers"].items()
            if r["completed"] and _finite(r[key])}
    if not vals:
        return None
    best = max(vals.values()) if sense == "max" else min(vals.values())
    return next(c for c, v in vals.items() if v == best)


def _better_index(record: dict, a: str, b: str) -> bool:
    sense = "min" if record["scenario"] == "load" else "max"
    x, y = (record["controllers"][c]["mean_index"] for c in (a, b))
    if not (_finite(x) and _finite(y)):
        return False
    return x >= y if sense == "max" else x <= y


def _median(values) -> float | None:
    vals = [v for v in values if _finite(v)]
    return float(np.median(vals)) if vals else None


def _speeds(records: list[dict], controller: str) -> dict:
    """The median and the largest of the runs' peak joint rotation speeds (rad/s), the case
    of the largest, and the largest peak translation speed (m/s) of ``controller``."""
    runs = [(r["controllers"][controller], r["case"]) for r in records]
    rot = [(run.get("peak_rotation_speed"), case) for run, case in runs
           if _finite(run.get("peak_rotation_speed"))]
    tra = [run.get("peak_translation_speed") for run, _ in runs
           if _finite(run.get("peak_translation_speed"))]
    fastest = max(rot, default=(None, None))
    return {"peak_rotation_speed_median": _median(v for v, _ in rot),
            "peak_rotation_speed_max": fastest[0], "fastest_case": fastest[1],
            "peak_translation_speed_max": max(tra, default=None)}


def summarise(records: list[dict]) -> dict:
    """Per scenario and controller: the counts and statistics of the module notes, and the
    goal fractions of TSGP against RR (on feasible cases)."""
    out: dict = {}
    for name in SCENARIOS:
        recs = [r for r in records if r["scenario"] == name]
        if not recs:
            continue
        feasible = [r for r in recs if _feasible(r)]
        rows = {}
        for c in recs[0]["controllers"]:
            runs = [r["controllers"][c] for r in recs]
            rows[c] = {
                "completed": sum(r["completed"] for r in runs),
                "joint_space_stops": sum(r["joint_space_stop"] for r in runs),
                "runs_with_guard_events": sum(bool(r["guard_events"]) for r in runs),
                "guard_events": sum(r["guard_events"] or 0 for r in runs),
                "max_error_median": _median(r["max_error"] for r in runs),
                "max_error_p95": (float(np.percentile([r["max_error"] for r in runs
                                                       if _finite(r["max_error"])], 95))
                                  if any(_finite(r["max_error"]) for r in runs) else None),
                "final_error_median": _median(r["final_error"] for r in runs),
                "mean_index_median": _median(r["mean_index"] for r in runs),
                "min_index_median": _median(r["min_index"] for r in runs),
                "min_distance_median": _median(r["min_distance"] for r in runs),
                "positive_clearance": sum(_finite(r["min_distance"]) and r["min_distance"] > 0
                                          for r in runs),
                "wins": sum(_winner(r) == c for r in feasible),
                **_speeds(recs, c),
            }
        goals, misses = _goals(name, feasible)
        fastest = _speeds(feasible, "tsgp") if "tsgp" in rows else {}
        out[name] = {"cases": len(recs), "feasible": len(feasible),
                     "controllers": rows, "goals": goals, "misses": misses,
                     "tsgp_fastest_feasible": {"peak_rotation_speed": fastest.get(
                         "peak_rotation_speed_max"), "case": fastest.get("fastest_case")}}
    return out


def _within(a: dict, b: dict) -> bool:
    """Whether run ``a`` completed with a max error at most ``b``'s + 0.1 mm (any, where
    ``b`` did not complete)."""
    return a["completed"] and _finite(a["max_error"]) and (
        not (b["completed"] and _finite(b["max_error"])) or a["max_error"] <= b["max_error"] + 1e-4)


def _tsgp_checks(name: str, record: dict) -> dict[str, bool | None]:
    """Per goal, whether TSGP meets it against RR on the feasible case ``record`` (``None``
    where the goal does not apply: the index where RR tracks, on a case RR does not track)."""
    t, rr = record["controllers"]["tsgp"], record["controllers"]["rr"]
    index = _better_index(record, "tsgp", "rr")
    checks: dict[str, bool | None] = {
        "tsgp_completed": t["completed"],
        "tsgp_error_within_rr_plus_0.1mm": _within(t, rr),
        "tsgp_error_below_1mm": t["completed"] and _finite(t["max_error"])
        and t["max_error"] < 1e-3,
        "tsgp_index_at_least_rr": index,
        # the index where RR's is one of the path (RR within FEASIBLE_ERROR)
        "tsgp_index_at_least_rr_where_rr_tracks": index if _tracks(rr) else None}
    if name == "obstacle":
        checks["tsgp_positive_clearance"] = _finite(t["min_distance"]) and t["min_distance"] > 0
    return checks


def _goals(name: str, feasible: list[dict]) -> tuple[dict, dict]:
    """TSGP against RR on the feasible cases: the fractions meeting each goal and, per goal,
    the cases that miss it (their numbers; empty dicts without such cases)."""
    if not feasible or "tsgp" not in feasible[0]["controllers"] \
            or "rr" not in feasible[0]["controllers"]:
        return {}, {}
    checks = [(r["case"], _tsgp_checks(name, r)) for r in feasible]
    goals: dict = {}
    misses: dict = {}
    for key in checks[0][1]:
        applies = [(case, c[key]) for case, c in checks if c[key] is not None]
        if applies:
            goals[key] = sum(bool(ok) for _, ok in applies) / len(applies)
            misses[key] = [case for case, ok in applies if not ok]
    if "qp-barrier" in feasible[0]["controllers"]:
        clear = [r for r in feasible if any(
            _tracks(c) and _finite(c["min_distance"]) and c["min_distance"] > 0
            for c in r["controllers"].values())]
        runs = [r["controllers"]["qp-barrier"] for r in clear]
        goals["qp_barrier_completed_on_clear_cases"] = (
            sum(x["completed"] for x in runs) / len(runs) if runs else 1.0)
        goals["qp_barrier_never_inside"] = float(all(
            not (x["completed"] and _finite(x["min_distance"]) and x["min_distance"] < 0)
            for r in feasible for x in [r["controllers"]["qp-barrier"]]))
    return goals, misses


def _pool_map(fn, cases: list, workers: int, quiet: bool, desc: str) -> list:
    if workers <= 1:
        return [fn(c) for c in tqdm(cases, desc=desc, disable=quiet)]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(workers) as pool:
        return list(tqdm(pool.imap(fn, cases), total=len(cases), desc=desc, disable=quiet))


def bench_scenarios(samples: int = 40, seed: int = 0, tier: str = "mild",
                    workers: int = 2, quiet: bool = False,
                    scenarios: tuple[str, ...] = SCENARIOS) -> dict:
    """Run ``samples`` cases of each scenario at ``tier`` on ``workers`` processes (at most 2
    by default); returns ``{"samples", "seed", "tier", "records", "summary", "wall_s"}``."""
    if tier not in TIERS:
        raise ValueError(f"tier must be one of {TIERS}, got {tier!r}")
    cases = [(name, tier, seed, k) for name in scenarios for k in range(samples)]
    t0 = time.perf_counter()
    records = _pool_map(_case, cases, workers, quiet, f"bench scenarios ({tier})")
    return {"samples": samples, "seed": seed, "tier": tier, "records": records,
            "summary": summarise(records), "wall_s": time.perf_counter() - t0}


def _mm(x) -> str:
    return "-" if not _finite(x) else f"{x * 1e3:.3f}"


def _peaks(row: dict) -> str:
    """``median / max`` of a controller's peak joint rotation speeds (rad/s)."""
    med, top = row["peak_rotation_speed_median"], row["peak_rotation_speed_max"]
    return "-" if not _finite(med) else f"{med:.3f}/{top:.3f}"


def table(result: dict) -> str:
    """The per-scenario tables of :func:`bench_scenarios`'s result, with TSGP's goals."""
    lines = [f"ctrqp bench scenarios: tier {result['tier']}, {result['samples']} cases per "
             f"scenario, seed {result['seed']}, wall {result['wall_s']:.0f} s"]
    head = (f"{'controller':<11}{'done':>6}{'js stop':>8}{'guarded':>8}{'max err':>9}"
            f"{'p95':>9}{'final':>8}{'mean idx':>10}{'min idx':>10}{'clear>0':>8}{'wins':>6}"
            f"{'peak w':>14}")
    for name, s in result["summary"].items():
        lines += ["", f"{name}: {s['cases']} cases, {s['feasible']} feasible (some controller "
                      f"within {FEASIBLE_ERROR * 1e3:.0f} mm); errors in mm, medians; peak w: "
                      "median / max over the runs of their peak joint rotation speed (rad/s)",
                  head, "-" * len(head)]
        for c, r in s["controllers"].items():
            idx = "-" if r["mean_index_median"] is None else f"{r['mean_index_median']:.4g}"
            mn = "-" if r["min_index_median"] is None else f"{r['min_index_median']:.4g}"
            lines.append(
                f"{c:<11}{r['completed']:>6}{r['joint_space_stops']:>8}"
                f"{r['runs_with_guard_events']:>8}{_mm(r['max_error_median']):>9}"
                f"{_mm(r['max_error_p95']):>9}{_mm(r['final_error_median']):>8}{idx:>10}"
                f"{mn:>10}{r['positive_clearance']:>8}{r['wins']:>6}{_peaks(r):>14}")
        if s["goals"]:
            lines.append("TSGP on feasible cases: " + ", ".join(
                f"{k.removeprefix('tsgp_')} {100 * v:.0f} %" for k, v in s["goals"].items()))
        fast = s.get("tsgp_fastest_feasible", {})
        if _finite(fast.get("peak_rotation_speed")):
            lines.append(f"TSGP's fastest joint rotation on feasible cases: "
                         f"{fast['peak_rotation_speed']:.3g} rad/s (case {fast['case']})")
        missed = {k: v for k, v in s.get("misses", {}).items() if v}
        if missed:
            lines.append(f"cases TSGP misses (`ctrqp compare --case {name}:{result['tier']}:"
                         f"{result['seed']}:N` reruns one): "
                         + "; ".join(f"{k.removeprefix('tsgp_')} {', '.join(map(str, v))}"
                                     for k, v in missed.items()))
    return "\n".join(lines)
