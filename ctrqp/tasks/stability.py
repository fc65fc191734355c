"""Elastic stability as a task: climb the stability measure in the null space and, for the QP,
keep it above a minimum (issue 11; the measure is :mod:`ctrqp.mechanics.stability`)."""

from __future__ import annotations

import math

import numpy as np

from ctrqp.derivatives import with_stability
from ctrqp.errors import TaskDefinitionError
from ctrqp.tasks.base import (
    AdaptiveGain,
    Inequality,
    Objective,
    Task,
    check_dt,
    check_gain,
    check_positive,
)
from ctrqp.tasks.manipulability import adaptive_gain

__all__ = ["ElasticStability"]


class ElasticStability(Task):
    """Keep the robot away from snapping: the elastic stability measure ``S(q)``
    (:attr:`ctrqp.mechanics.Shape.stability`: ``det(B_u) (sum E I)^2``, 1 for straight
    torsion-free tubes, zero at a bifurcation, negative when unstable) and its q-gradient by
    derivative propagation (:func:`ctrqp.mechanics.stability.stability_gradient`).

    ``objective`` (eq. GPM_equation): maximise ``log S`` with gain ``gain`` (``adaptive`` as
    for :class:`~ctrqp.tasks.Manipulability`). Its gradient ``grad S / S =
    tr(B_u^-1 dB_u/dq)`` grows like ``1 / S`` toward a bifurcation, so the null-space motion
    steers away hardest where snapping is near. On an unstable equilibrium (``S <= 0``) the
    gradient is ``grad S / |S|``: it drives the measure up, back through zero. The objective's
    ``value`` is ``S``.

    ``inequality`` (QP only): the first-order barrier ``S + dt grad S . q-dot >= minimum``
    as a velocity damper, ``-grad S . q-dot <= barrier_gain (S - minimum) / dt``: the
    measure may close ``barrier_gain`` of its distance to ``minimum`` per step (and is pushed
    back when below it), like the hard joint limits of :class:`~ctrqp.tasks.JointLimits`.

    ``objective=False`` / ``barrier=False`` switch either part off.
    """

    type_name = "elastic_stability"

    needs_stability = True

    def __init__(self, *, gain: float = 1.0, minimum: float = 0.05, barrier_gain: float = 0.5,
                 adaptive: bool | float | AdaptiveGain | None = None, objective: bool = True,
                 barrier: bool = True,
                 name: str = "elastic_stability") -> None:
        super().__init__(name=name)
        if isinstance(gain, bool) or not isinstance(gain, (int, float)) or not math.isfinite(
                gain):
            raise TaskDefinitionError(f"ElasticStability gain must be a finite number, got "
                                      f"{gain!r}")
        self.gain = float(gain)
        self.minimum = check_positive(minimum, "ElasticStability minimum", allow_zero=True)
        self.barrier_gain = check_gain(barrier_gain, "ElasticStability barrier_gain")
        self.adaptive = adaptive_gain(adaptive)
        self.use_objective = bool(objective)
        self.use_barrier = bool(barrier)
        if not (self.use_objective or self.use_barrier):
            raise TaskDefinitionError("ElasticStability with objective=False and barrier=False "
                                      "does nothing")

    @property
    def recorded_index(self) -> str | None:
        """``stability`` when the task maximises the measure (``objective=True``)."""
        return "stability" if self.use_objective else None

    def measure(self, kin) -> tuple[float, np.ndarray]:
        """``(S, grad S)`` at the kinematics' shape: from ``kin`` when it carries them
        (:func:`~ctrqp.derivatives.with_stability`), else computed (and cached on the shape's
        test)."""
        if kin.stability_gradient is None:
            kin = with_stability(kin)
        return float(kin.stability), kin.stability_gradient

    def objective(self, kin) -> Objective | None:
        if not self.use_objective:
            return None
        value, grad = self.measure(kin)
        if value == 0.0:  # exactly at a bifurcation: no direction
            return None
        return Objective(grad / abs(value), self.gain, adaptive=self.adaptive, value=value,
                         name=self.name)

    def inequality(self, kin, dt) -> Inequality | None:
        if not self.use_barrier:
            return None
        dt = check_dt(dt)
        value, grad = self.measure(kin)
        h = np.array([self.barrier_gain * (value - self.minimum) / dt])
        return Inequality(G=-grad[None, :], h=h, names=self.row_names("minimum"))
