"""The joint space of a robot as linear rows in ``q``, and the kinks of its forward map.

Both are built by :class:`ctrqp.description.RobotDescription` (``joint_space``, ``kinks``)
from the tube lengths and limits; the limit-safe solvers, the control loop's guard and its
step checks read them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = ["JOINT_MARGIN", "JointSpace", "Kinks", "valid_q"]


JOINT_MARGIN = 1e-4
"""Distance (m) that limit-safe steps keep from the joint-space boundary (where the adaptive
joint-limit weight is infinite): the default margin of :meth:`JointSpace.step_rows`."""


@dataclass(frozen=True)
class JointSpace:
    """The joint space as a polytope ``G q <= c`` (``alpha`` free); ``names`` label the rows.

    With ordered bases the rows are the box ``lo <= gamma <= hi`` of
    :attr:`RobotDescription.gamma_bounds` (``gamma`` is affine in ``q``); without, the gamma
    limits and ``beta_i <= 0``.
    """

    G: np.ndarray
    c: np.ndarray
    names: tuple[str, ...]

    def slack(self, q: np.ndarray) -> np.ndarray:
        """``c - G q`` (m): >= 0 inside."""
        return self.c - self.G @ q

    def step_rows(self, q: np.ndarray, dt: float, margin: float = JOINT_MARGIN
                  ) -> tuple[np.ndarray, np.ndarray]:
        """``(G, h)`` with ``G q-dot <= h`` keeping every row ``margin`` inside over the step
        ``dt``, or, where it is already closer, no closer: ``G (q + dt q-dot) <=
        max(c - margin, G q)``. ``q-dot = 0`` always satisfies them."""
        return self.G, np.maximum(self.slack(q) - margin, 0.0) / dt

    def step_fraction(self, q: np.ndarray, step: np.ndarray, margin: float = JOINT_MARGIN
                      ) -> float:
        """The largest ``tau`` in ``[0, 1]`` with ``q + tau step`` inside the rows of
        :meth:`step_rows` (a ratio test; 1 when the whole step stays inside)."""
        room = np.maximum(self.slack(q) - margin, 0.0)
        rate = self.G @ step
        tau = 1.0
        for k in np.flatnonzero(rate > room):
            tau = min(tau, float(room[k] / rate[k]))
        return max(tau, 0.0)


@dataclass(frozen=True)
class Kinks:
    """Hyperplanes ``K q + e = 0`` of the joint space on which the forward map ``q -> shape``
    has a kink (is continuous but not differentiable), ``names`` labelling them.

    A curvature transition of tube ``i`` (``s_t,i = beta_i + l_s,i``) passing the end of an
    outer tube ``j > i`` (``s_e,j = beta_j + l_j``) changes the stiffness sum at the jump of
    ``u*_i`` (eq. kinematics_relations), so ``d shape / d beta`` jumps there; so it does when
    the transition passes the constraint plane ``s = 0`` (behind it the curved section is
    clipped and stops moving with ``beta_i``). The Jacobians are one-sided on each side.
    """

    K: np.ndarray
    e: np.ndarray
    names: tuple[str, ...]

    def values(self, q: np.ndarray) -> np.ndarray:
        """``K q + e`` (m): the sign says on which side of each kink ``q`` is."""
        return self.K @ q + self.e

    def first_crossing(self, q: np.ndarray, step: np.ndarray) -> tuple[float, int] | None:
        """``(tau, k)``: the smallest ``tau`` in ``(0, 1]`` at which ``q + tau step`` crosses
        kink ``k`` (strictly, from one side to the other), or ``None``."""
        h0 = self.values(q)
        rate = self.K @ step
        crossing = np.flatnonzero(h0 * (h0 + rate) < 0.0)
        if crossing.size == 0:
            return None
        taus = -h0[crossing] / rate[crossing]
        j = int(np.argmin(taus))
        return float(taus[j]), int(crossing[j])


@njit(cache=True)
def valid_q(q: np.ndarray, table: np.ndarray, tolerance: float) -> bool:
    """Whether the joint vector ``q`` passes the checks of
    :meth:`ctrqp.description.RobotDescription.check_q` without ``strict``: finite, every
    ``beta_i <= 0``, the tube ends ``s_e,i = beta_i + l_i`` in order within ``tolerance``
    and ``s_e,n > 0`` (``table``: the tube table, lengths in column 4)."""
    for k in range(q.shape[0]):
        if not math.isfinite(q[k]):
            return False
    previous = math.inf
    for i in range(table.shape[0]):
        beta = q[2 * i + 1]
        end = beta + table[i, 4]
        if beta > 0.0 or previous < end - tolerance:
            return False
        previous = end
    return previous > 0.0
