"""The robot: its description (:mod:`ctrqp.description`) with the mechanics entry points, and
the presets.

``Robot.solve`` (the Cosserat-rod BVP by shooting) and ``Robot.kinematics`` (derivative
propagation) sit on top of :mod:`ctrqp.mechanics` and :mod:`ctrqp.derivatives`; the
description itself knows nothing of them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ctrqp.derivatives import Hessians, Kinematics, kinematics, with_stability
from ctrqp.description import DEFAULT_MAX_STEP, ENDS_TOLERANCE, RobotDescription, Tube
from ctrqp.errors import RobotDefinitionError
from ctrqp.mechanics.shape import Shape
from ctrqp.mechanics.shooting import find_equilibria, solve_shape

__all__ = ["DEFAULT_MAX_STEP", "ENDS_TOLERANCE", "PRESETS", "Robot", "Tube", "four_tube_robot",
           "paper_robot", "preset", "two_tube_robot"]

Guess = Shape | np.ndarray | None


class Robot(RobotDescription):
    """A concentric tube robot (tubes innermost first) with its mechanics.

    Everything of :class:`~ctrqp.description.RobotDescription` (tubes, limits, joint-space
    helpers such as :meth:`q_from` and :meth:`check_q`), plus :meth:`solve` and
    :meth:`kinematics`.
    """

    def solve(self, q: ArrayLike, wrench: ArrayLike | None = None, *,
              guess: Guess = None, check_stability: bool = True,
              fallbacks: bool = True, prefer_stable: bool = True,
              start: np.ndarray | None = None) -> Shape:
        """Solve the Cosserat-rod BVP (eqs. ode_kinematics .. boundary_definition) by shooting.

        ``wrench = [F, L]`` is the tip wrench in the world frame (N, N m). ``guess`` is a
        previous :class:`Shape` (or its ``y_u0``) to warm-start from; it selects the
        equilibrium branch to follow. Raises :class:`ConvergenceError` if no solution is found.
        With ``check_stability`` an elastically unstable solution raises an
        :class:`~ctrqp.errors.UnstableEquilibriumWarning`; ``fallbacks=False`` skips the
        snap-through, cold and multi-start fallbacks (see :mod:`ctrqp.mechanics.shooting`).
        A cold solve that finds an unstable equilibrium looks for a stable one unless
        ``prefer_stable=False``. ``start`` (with a :class:`Shape` guess) is the ``y_u(0)`` the
        warm iterations start from (a predictor along the branch).
        """
        return solve_shape(self, q, wrench, guess=guess, check_stability=check_stability,
                           fallbacks=fallbacks, prefer_stable=prefer_stable, start=start)

    def kinematics(self, q: ArrayLike, wrench: ArrayLike | None = None,
                   *, hessians: Hessians = False, points: Sequence[float] | None = None,
                   guess: Guess = None, stability: bool = False) -> Kinematics:
        """Shape, spatial Jacobian ``J``, compliance ``C`` (and with ``hessians`` their
        q-derivatives; ``hessians="J"``: those of ``J`` alone) by derivative propagation
        (eqs. Jacob_derive, grad_J_C); with
        ``stability`` also ``kin.stability``, ``kin.stability_index`` and
        ``kin.stability_gradient``."""
        kin = kinematics(self, q, wrench, hessians=hessians, points=points, guess=guess)
        return with_stability(kin) if stability else kin

    def equilibria(self, q: ArrayLike, wrench: ArrayLike | None = None) -> list[Shape]:
        """Every distinct equilibrium of ``q`` under ``wrench`` that a deterministic
        multi-start finds, stable ones first, each with its :attr:`Shape.stability`
        (:func:`ctrqp.mechanics.shooting.find_equilibria`)."""
        return find_equilibria(self, q, wrench)


NITI_E = 60e9
"""Young's modulus of the presets' NiTi tubes (Pa), the paper's Table 2."""

NITI_G = 23.1e9
"""Shear modulus of the presets' NiTi tubes (Pa), the paper's Table 2."""

PAPER_TUBES = (  # ID, OD, straight, curved (m), curvature (1/m)
    (0.640e-3, 0.840e-3, 0.500, 0.040, 20.0),
    (0.953e-3, 1.270e-3, 0.250, 0.050, 10.0),
    (1.400e-3, 1.600e-3, 0.100, 0.050, 5.0),
)
"""The paper's Table 2, innermost first."""


def _niti(spec, gamma_limits, max_step: float, name: str) -> Robot:
    tubes = tuple(Tube(inner_diameter=i, outer_diameter=o, straight_length=ls, curved_length=lc,
                       curvature=k, youngs_modulus=NITI_E, shear_modulus=NITI_G,
                       gamma_min=lo, gamma_max=hi)
                  for (i, o, ls, lc, k), (lo, hi) in zip(spec, gamma_limits, strict=True))
    return Robot(tubes, max_step=max_step, name=name)


def paper_robot(max_step: float = DEFAULT_MAX_STEP) -> Robot:
    """The three-tube robot of the paper's Table 2 (gamma limits 10 .. 200 mm)."""
    return _niti(PAPER_TUBES, [(0.010, 0.200)] * 3, max_step, "paper")


def two_tube_robot(max_step: float = DEFAULT_MAX_STEP) -> Robot:
    """A two-tube robot: the paper's tubes 1 and 2 (Table 2; curvatures 20 and 10 1/m,
    curved 40 and 50 mm), gamma limits 10 .. 200 mm."""
    return _niti(PAPER_TUBES[:2], [(0.010, 0.200)] * 2, max_step, "two_tube")


FOURTH_TUBE = (1.700e-3, 2.000e-3, 0.050, 0.030, 2.0)
"""The outer tube of :func:`four_tube_robot`: ID 1.7 mm, OD 2.0 mm, straight 50 mm, curved
30 mm, curvature 2 1/m (a stiff, nearly straight guide)."""


def four_tube_robot(max_step: float = DEFAULT_MAX_STEP) -> Robot:
    """A four-tube robot: the paper's three tubes (Table 2, gamma 10 .. 200 mm) inside the
    stiff outer guide :data:`FOURTH_TUBE` (gamma 10 .. 80 mm, its length)."""
    return _niti((*PAPER_TUBES, FOURTH_TUBE), [(0.010, 0.200)] * 3 + [(0.010, 0.080)],
                 max_step, "four_tube")


PRESETS = {"paper": paper_robot, "two_tube": two_tube_robot, "four_tube": four_tube_robot}
"""Preset robots by name (task files' ``[robot] preset = ...``, ``ctrqp info --preset``)."""


def preset(name: str, max_step: float = DEFAULT_MAX_STEP) -> Robot:
    """The preset robot ``name`` (one of :data:`PRESETS`)."""
    if name not in PRESETS:
        raise RobotDefinitionError(f"unknown robot preset {name!r} (available: "
                                   f"{', '.join(PRESETS)})")
    return PRESETS[name](max_step)
