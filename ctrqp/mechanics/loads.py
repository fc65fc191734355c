"""Plausibility of the tip load: the Euler load of the extended robot and the warning for a
compressive force far beyond it."""

from __future__ import annotations

import math
import warnings

import numpy as np

from ctrqp.errors import CompressiveLoadWarning

__all__ = ["EULER_FACTOR", "compressive_force", "euler_load", "warn_compressive_load"]

EULER_FACTOR = 10.0
"""A compressive tip force above this many Euler loads raises
:class:`~ctrqp.errors.CompressiveLoadWarning`."""


def euler_load(robot, length: float) -> float:
    """``pi^2 sum(E I) / (4 L^2)`` (N): the buckling load of a clamped-free column of length
    ``length`` as stiff as all tubes together -- an upper bound for the robot's."""
    return math.pi**2 * float(robot.tube_table[:, 0].sum()) / (4.0 * length**2)


def compressive_force(wrench: np.ndarray) -> float:
    """The tip force component pushing toward the base along the base axis ``e3`` (N)."""
    return max(0.0, -float(wrench[2]))


def warn_compressive_load(shape, stacklevel: int = 4) -> None:
    """Warn when the tip force of ``shape`` is more than :data:`EULER_FACTOR` Euler loads of
    the robot extended to ``shape.length``."""
    push = compressive_force(shape.wrench)
    limit = euler_load(shape.robot, shape.length)
    if push > EULER_FACTOR * limit:
        warnings.warn(CompressiveLoadWarning(
            f"a compressive tip force of {push:.3g} N is {push / limit:.0f} times the Euler "
            f"load {limit:.3g} N of the robot extended to {shape.length * 1e3:.0f} mm"),
            stacklevel=stacklevel)
