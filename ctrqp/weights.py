"""Adaptive joint-limit weights of the paper's Section IV-A (eq. primary_cost).

The weight matrix ``W(q) = diag([1, w_1, 1, w_2, ..., 1, w_n])`` leaves the rotations
``alpha_i`` unweighted and penalises the translation ``beta_i`` of tube ``i`` through::

    w_i = 1 + | (g_max - g_min)^2 (g - g_bar) / (2 (g_max - g)^2 (g - g_min)^2) |,

evaluated on the exposed length ``g = gamma_i`` of tube ``i`` (``gamma_i = s_e,i - s_e,i+1``,
``gamma_n = s_e,n``, ``s_e,i = beta_i + l_i``) with ``g_bar = (g_min + g_max) / 2``. It is 1 at
the middle of the range and grows without bound at either limit.

Only the diagonal is returned (a vector of length ``2 n``, the ``q`` order); build the
matrix with ``np.diag`` where one is needed. ``W^-1/2`` is ``1 / sqrt(w)`` element-wise.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ctrqp.description import ENDS_TOLERANCE
from ctrqp.errors import ConfigurationError, RobotDefinitionError
from ctrqp.joint_space import valid_q

__all__ = ["joint_limit_weights", "joint_limit_weights_derivative"]

_EPS8 = 8.0 * float(np.finfo(np.float64).eps)

_LAST: list[tuple] = []
"""The last evaluation ``(robot, (shape, bytes) of q, (w, slope))``: the tasks of a stack and
the recorded indices at one ``q`` share it."""


def _exposed_and_limits(robot, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exposed lengths and finite limits of a valid ``q``; raises on a gamma at/over a limit."""
    gamma = robot.exposed_lengths(robot.check_q(q), check=False)
    lo, hi = robot.gamma_limits
    if not (np.isfinite(lo) & np.isfinite(hi) & (lo < gamma) & (gamma < hi)).all():
        for i in range(robot.n):
            if not (np.isfinite(lo[i]) and np.isfinite(hi[i])):
                raise RobotDefinitionError(
                    f"tube {i + 1} has joint limits [{lo[i]:.6g}, {hi[i]:.6g}] m: the adaptive "
                    "joint-limit weight (Section IV-A) needs finite gamma_min and gamma_max")
            if not lo[i] < gamma[i] < hi[i]:
                raise ConfigurationError(
                    f"tube {i + 1}: exposed length gamma_{i + 1} = {gamma[i]:.9g} m is not "
                    f"strictly inside its limits ({lo[i]:.6g}, {hi[i]:.6g}) m; the joint-limit "
                    f"weight w_{i + 1} is infinite there")
    return gamma, lo, hi


@njit(cache=True, error_model="numpy")
def _weights_at(q: np.ndarray, table: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                tolerance: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(w, dw/dgamma, ok)`` at the joints ``q`` in one call: ``ok`` where ``q`` is valid
    (:func:`~ctrqp.joint_space.valid_q`), every exposed length strictly inside finite limits
    and the weights finite (the caller reports what is wrong otherwise)."""
    n = table.shape[0]
    g = np.empty(n)
    if not valid_q(q, table, tolerance):
        return g, g, False
    for i in range(n):
        g[i] = q[2 * i + 1] + table[i, 4]
        if i > 0:
            g[i - 1] -= g[i]
    for i in range(n):
        if not (math.isfinite(lo[i]) and math.isfinite(hi[i]) and lo[i] < g[i] < hi[i]):
            return g, g, False
    w, slope = _weight_terms(g, lo, hi)
    for i in range(n):
        if not (math.isfinite(w[i]) and math.isfinite(slope[i])):
            return w, slope, False
    return w, slope, True


@njit(cache=True, error_model="numpy")
def _weight_terms(g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``w_i`` of eq. primary_cost and ``dw_i / dgamma_i`` (inf / NaN where ``g`` is
    numerically at a limit)."""
    w = np.empty(len(g))
    slope = np.empty(len(g))
    for i in range(len(g)):
        a = hi[i] - g[i]  # distance to the upper limit (> 0)
        b = g[i] - lo[i]  # distance to the lower limit (> 0)
        k = 0.5 * (hi[i] - lo[i]) ** 2
        d = g[i] - 0.5 * (lo[i] + hi[i])  # g - g_bar
        inv = 1.0 / (a * a * b * b)
        f = k * d * inv
        w[i] = 1.0 + abs(f)
        if abs(d) <= _EPS8 * max(abs(lo[i]), abs(hi[i])):
            slope[i] = 0.0  # the kink of |f| at g = g_bar (to rounding of g_bar itself)
        else:  # f'(g) = k / (a^2 b^2) [1 + 4 (g - g_bar)^2 / (a b)] > 0, |f|' = sign(d) f'
            slope[i] = np.sign(d) * k * inv * (1.0 + 4.0 * d * d / (a * b))
    return w, slope


def _weights_and_slopes(robot, q) -> tuple[np.ndarray, np.ndarray]:
    """``(w, dw/dgamma)`` for the n tubes, all finite (raises otherwise); see :data:`_LAST`."""
    arr = np.asarray(q, dtype=np.float64)
    key = (arr.shape, arr.tobytes())
    if _LAST and _LAST[0][0] is robot and _LAST[0][1] == key:
        return _LAST[0][2]
    lo, hi = robot.gamma_limits
    if arr.shape == (robot.dof,):
        w, slope, ok = _weights_at(arr, robot.tube_table, lo, hi, ENDS_TOLERANCE)
        if ok:
            _LAST[:] = [(robot, key, (w, slope))]
            return w, slope
    g, lo, hi = _exposed_and_limits(robot, q)  # raises, naming what is wrong
    w, slope = _weight_terms(g, lo, hi)
    if not (np.isfinite(w) & np.isfinite(slope)).all():
        i = int(np.flatnonzero(~(np.isfinite(w) & np.isfinite(slope)))[0])
        raise ConfigurationError(
            f"tube {i + 1}: exposed length gamma_{i + 1} = {g[i]:.17g} m is numerically at "
            f"its limits ({lo[i]:.6g}, {hi[i]:.6g}) m: the joint-limit weight overflows")
    _LAST[:] = [(robot, key, (w, slope))]
    return w, slope


def joint_limit_weights(robot, q: ArrayLike) -> np.ndarray:
    """Diagonal of the adaptive joint-limit weight ``W(q)`` of Section IV-A, shape ``(2 n,)``.

    Entries at the ``alpha_i`` positions are 1; the entry at ``beta_i`` is ``w_i`` evaluated on
    the exposed length ``gamma_i``. Raises :class:`ConfigurationError` for an invalid ``q``
    or when some ``gamma_i`` is not strictly inside ``(gamma_min, gamma_max)`` (the weight
    would be infinite), and :class:`RobotDefinitionError` for a tube without finite limits.
    The result is always finite and ``>= 1``.
    """
    w, _ = _weights_and_slopes(robot, q)
    diag = np.ones(robot.dof)
    diag[1::2] = w
    return diag


def joint_limit_weights_derivative(robot, q: ArrayLike) -> np.ndarray:
    """``dW[i, k] = d W_ii / d q_k`` of :func:`joint_limit_weights`, shape ``(2 n, 2 n)``.

    Analytic: ``gamma_i = beta_i + l_i - beta_{i+1} - l_{i+1}`` (``gamma_n = beta_n + l_n``),
    so row ``2 i + 1`` (the weight of ``beta_i``, 0-based ``i``) holds ``dw_i/dgamma_i`` at
    column ``2 i + 1`` and ``-dw_i/dgamma_i`` at column ``2 i + 3``; the alpha rows and
    columns are zero. ``w_i`` has a kink at the middle ``gamma_i = g_bar`` (the absolute
    value); there (to within the rounding of ``g_bar``) the derivative is taken as 0, the mean
    of its two one-sided values.
    Raises like :func:`joint_limit_weights`.
    """
    _, slope = _weights_and_slopes(robot, q)
    n = robot.n
    dW = np.zeros((robot.dof, robot.dof))
    for i in range(n):
        r = 2 * i + 1
        dW[r, r] = slope[i]
        if i + 1 < n:
            dW[r, r + 2] = -slope[i]
    return dW
