"""Cosserat-rod mechanics of concentric tube robots (paper Section II-A).

:mod:`~ctrqp.mechanics.core` is the numba core (segments, right-hand side, sixth-order
Runge-Kutta, boundary residual), :mod:`~ctrqp.mechanics.jets` its second-order Taylor
arithmetic (:mod:`~ctrqp.mechanics.fused` the hand-fused right-hand sides),
:mod:`~ctrqp.mechanics.shooting` the robust shooting solver (its stages in
:mod:`~ctrqp.mechanics.stages` and :mod:`~ctrqp.mechanics.folds`, the start of a cold
unloaded solve in :mod:`~ctrqp.mechanics.torsion`),
:mod:`~ctrqp.mechanics.shape` the solved :class:`Shape` and
:mod:`~ctrqp.mechanics.stability` its elastic stability (the Jacobi test).
"""

from ctrqp.mechanics.shape import Shape
from ctrqp.mechanics.shooting import find_equilibria, solve_shape
from ctrqp.mechanics.stability import Stability, elastic_stability, stability_gradient

__all__ = ["Shape", "Stability", "elastic_stability", "find_equilibria", "solve_shape",
           "stability_gradient"]
