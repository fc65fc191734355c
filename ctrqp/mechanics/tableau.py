"""Butcher tableaux of the explicit fixed-step Runge-Kutta schemes of the numba core.

A tableau is ``(A, b)``: the strictly lower-triangular stage matrix (``s x s``) and the
weights (``1 x s``); the nodes ``c = A 1`` are not needed, the right-hand side being autonomous
on each segment's normalised parameter (see :mod:`ctrqp.mechanics.core`).

* :data:`RK6` -- Butcher's seven-stage sixth-order method (J. C. Butcher, "On Runge-Kutta
  processes of high order", J. Austral. Math. Soc. 4, 1964), the core's scheme: a third of
  the first release's RK4 steps (3 mm) at a higher accuracy (README, accuracy study).
"""

from __future__ import annotations

import numpy as np


def _tableau(rows, weights) -> tuple[np.ndarray, np.ndarray]:
    s = len(weights)
    A = np.zeros((s, s))
    for i, row in enumerate(rows, start=1):
        A[i, :len(row)] = row
    A.setflags(write=False)
    b = np.array([weights], dtype=np.float64)
    b.setflags(write=False)
    return A, b


RK6 = _tableau(
    [[1 / 3],
     [0.0, 2 / 3],
     [1 / 12, 1 / 3, -1 / 12],
     [-1 / 16, 9 / 8, -3 / 16, -3 / 8],
     [0.0, 9 / 8, -3 / 8, -3 / 4, 1 / 2],
     [9 / 44, -9 / 11, 63 / 44, 18 / 11, 0.0, -16 / 11]],
    [11 / 120, 0.0, 27 / 40, 27 / 40, -4 / 15, -4 / 15, 11 / 120])
"""Butcher's sixth-order Runge-Kutta method (7 stages, nodes 0, 1/3, 2/3, 1/3, 1/2, 1/2,
1)."""
