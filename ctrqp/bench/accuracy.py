"""Accuracy against an independent integrator: the SciPy DOP853 reference of a shape and its
kinematics, the error measures, and the accuracy study behind the README's table
(:func:`accuracy`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ctrqp.bench import sets
from ctrqp.bench.common import codes, emit, module, robot_of, run_cases
from ctrqp.derivatives import propagate
from ctrqp.errors import CtrqpError
from ctrqp.mechanics import core
from ctrqp.mechanics.adaptive import evaluate_adaptive
from ctrqp.robot import preset as preset_robot

__all__ = ["ACCURACY_STEPS", "REFERENCE_RTOL", "accuracy", "errors", "reference_kinematics",
           "reference_solution", "relative_error"]

REFERENCE_RTOL = 1e-10
"""Relative tolerance of the SciPy DOP853 reference (absolute: ``1e-2`` of it)."""


def reference_solution(robot, q, w, yu, rtol: float = REFERENCE_RTOL):
    """``(y_u(0), tip position)`` by shooting with SciPy DOP853 from ``yu`` (Newton on the
    adaptive first-order jets, down to a residual of 1e-12)."""
    S1 = core.unknown_seeds(robot.n)
    for _ in range(10):
        Y, b, _ = evaluate_adaptive(robot, q, w, yu, S1, method="DOP853", rtol=rtol,
                                    atol=rtol * 1e-2)
        if np.abs(b[:, 0]).max() < 1e-12:
            break
        yu = yu - np.linalg.solve(b[:, 1:], b[:, 0])
    return yu, Y[9:12, 0].copy()


def reference_kinematics(shape, *, hessians: bool = True, rtol: float = REFERENCE_RTOL):
    """The tip position and the kinematics (J, C and with ``hessians`` dJ, dC) of the
    equilibrium next to ``shape``, everything integrated by SciPy DOP853 at ``rtol``: the same
    derivative propagation (:func:`ctrqp.derivatives.propagate`) on an independent
    integrator."""
    robot = shape.robot
    q, w = shape.q, shape.wrench
    yu, tip = reference_solution(robot, q, w, shape.y_u0, rtol)
    ref = dataclasses.replace(shape, y_u0=yu, _bc=[])

    def integrate(S1, R, pts):
        Y, b, evals = evaluate_adaptive(robot, q, w, yu, S1, R, method="DOP853", rtol=rtol,
                                        atol=rtol * 1e-2)
        return Y, b, np.zeros((0, *Y.shape)), evals

    return tip, propagate(ref, integrate, hessians=hessians)


def relative_error(a, b) -> float:
    """``max |a - b| / max |b|``."""
    return float(np.abs(a - b).max() / np.abs(b).max())


def errors(tip, kin, ref_tip, ref) -> dict:
    """Tip error (m) and the relative errors ``max |X - X_ref| / max |X_ref|`` of J, C (and
    dJ, dC when both have them)."""
    out = {"tip": float(np.linalg.norm(tip - ref_tip)), "J": relative_error(kin.J, ref.J),
           "C": relative_error(kin.C, ref.C)}
    if kin.dJ is not None and ref.dJ is not None:
        out["dJ"] = relative_error(kin.dJ, ref.dJ)
        out["dC"] = relative_error(kin.dC, ref.dC)
    return out


ACCURACY_STEPS = (0.012, 0.009, 0.006, 0.004, 0.003, 0.002)
"""Step bounds (m) of the accuracy study."""


def _accuracy_case(args):
    case, steps, baseline, preset = args
    robot = preset_robot(preset)
    try:
        previous = robot.solve(case.previous, case.wrench)
        shape = robot.solve(case.q, case.wrench, guess=previous)
    except CtrqpError:
        return None
    ref_tip, ref = reference_kinematics(shape)
    out = {}
    for pkg in codes(baseline):
        kin_at = module(pkg, "derivatives").kinematics_at
        for step in steps:
            r = robot_of(pkg, preset, step)
            s = r.solve(case.q, case.wrench, guess=r.solve(case.previous, case.wrench))
            out[(pkg.__name__, step)] = errors(s.tip_position, kin_at(s, hessians=True),
                                               ref_tip, ref)
    return out


def accuracy(samples: int = 30, seed: int = 0, steps=ACCURACY_STEPS, json_path: str | None = None,
             quiet: bool = False, workers: int = 2, *, baseline: str | None = None,
             preset: str = "paper") -> dict:
    """The README's accuracy table: max over the honest set of the tip error (m) and the
    relative errors of J, C, dJ, dC against the DOP853 reference (rtol 1e-10), per step bound
    (and for the baseline package on the same configurations), for the robot ``preset``;
    ``worst_case`` names, per column, the configuration (its index in
    :func:`ctrqp.bench.sets.honest_cases`) where each maximum is reached."""
    cases = sets.honest_cases(preset_robot(preset), samples, seed)
    done = run_cases(_accuracy_case, [(c, tuple(steps), baseline, preset) for c in cases],
                     workers, quiet, "bench accuracy", baseline)
    solved = [i for i, r in enumerate(done) if r]
    rows = [done[i] for i in solved]
    names = [pkg.__name__ for pkg in codes(baseline)]
    keys = ("tip", "J", "C", "dJ", "dC")
    result = {"samples": samples, "seed": seed, "preset": preset, "solved": len(rows),
              **sets.fractions(cases),
              "reference": f"DOP853 rtol {REFERENCE_RTOL:g}", "table": {}, "worst_case": {}}
    lines = [f"accuracy against DOP853 (rtol {REFERENCE_RTOL:g}), {preset} robot, max over "
             f"{len(rows)} of "
             f"{sets.describe(cases)} (seed {seed}):",
             f"{'code':14}{'max_step':>10}" + "".join(f"{k:>10}" for k in keys)]
    for name in names:
        for step in steps:
            column = f"{name} {step * 1e3:g}mm"
            errors_at = [r[(name, step)] for r in rows]
            at = {k: int(np.argmax([e[k] for e in errors_at])) for k in keys}
            worst = {k: errors_at[at[k]][k] for k in keys}
            result["table"][column] = worst
            result["worst_case"][column] = {k: solved[at[k]] for k in keys}
            lines.append(f"{name:14}{step * 1e3:>8g}mm" + "".join(f"{worst[k]:>10.2e}"
                                                                  for k in keys))
    step = core.STEP_BOUND if core.STEP_BOUND in steps else steps[0]
    lines.append(f"worst configurations at {step * 1e3:g} mm (index in the honest set, "
                 "ctrqp.bench.sets.honest_cases): " + ", ".join(
                     f"{k} #{i}" for k, i in
                     result["worst_case"][f"{names[0]} {step * 1e3:g}mm"].items()))
    return emit(result, lines, json_path, quiet)
