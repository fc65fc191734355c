"""Row layout of the numba core's jet array ``T`` (see :mod:`ctrqp.mechanics.core`).

Inputs ``x = [q (2n), F (3), L (3), y_u(0) (n + 2)]`` in rows ``0 .. 3n + 7`` (the paper's x,
eq. boundary_definition), the segment-length jet in row :func:`length_row`, then the state
blocks ``y`` (all jets), for ``n`` tubes::

    [R (9, row-major), p (3), theta_2..theta_n, u_1z..u_nz, m_x^b, m_y^b]
"""

from __future__ import annotations

from numba import njit

from ctrqp.mechanics.jets import FASTMATH

IP = 9
"""First state index of the position ``p``."""

ITH = 12
"""First state index of ``theta_2``."""


@njit(cache=True, fastmath=FASTMATH)
def state_size(n):
    """Number of state entries for ``n`` tubes."""
    return 13 + 2 * n


@njit(cache=True, fastmath=FASTMATH)
def length_row(n):
    """Row of the segment-length jet, after the ``3n + 8`` input rows."""
    return 3 * n + 8
