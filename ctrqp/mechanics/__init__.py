"""Cosserat-rod mechanics of concentric tube robots (paper Section II-A).

:mod:`~ctrqp.mechanics.core` is the numba core (segments, right-hand side, RK4, boundary
residual), :mod:`~ctrqp.mechanics.jets` its second-order Taylor arithmetic,
:mod:`~ctrqp.mechanics.shooting` the robust shooting solver and
:mod:`~ctrqp.mechanics.shape` the solved :class:`Shape`.
"""

from ctrqp.mechanics.shape import Shape
from ctrqp.mechanics.shooting import solve_shape

__all__ = ["Shape", "solve_shape"]
