"""Velocity / compliance manipulability indices and their analytic q-gradients.

Paper Sections II-B and IV-B:

* VMI ``mu_v = sqrt(det(J J^T))`` (eqs. VME_def, velo_manipul_def), optionally of the
  joint-limit weighted Jacobian ``J_w = J W^-1/2`` (Section IV-B, scenario 1);
* CMI ``mu_c = sqrt(det(C C^T))`` (eq. CME_def and the CMI definition after it);
* oriented VMI ``mu^d_v(q, rho) = [rho^T (J J^T)^-1 rho]^-1/2`` (eq. oriented_VMI) with
  gradient eq. grad_mu;
* weighted whole-body VMI ``mu_o = sum_j c_j mu^d_{j,v}(q, rho_j)`` (eq. body_manipul);
* oriented compliance ``mu^d_c(q, nu) = [nu^T (C C^T)^-1 nu]^-1/2`` (eq.
  compliance_definition).

Conventions
-----------
``J`` / ``C`` may be any row (and column) selection of the robot's matrices, e.g. the tip
position Jacobian ``kin.Jp`` (3 x 2n) or the force-to-position compliance ``kin.Cp[:, :3]``;
they need at least as many columns as rows (otherwise ``J J^T`` is singular for every ``q``,
which is reported as an error). Derivative arrays carry the differentiation variable on the
*last* axis, like ``kin.dJ[:, :, k] = dJ/dq_k``: for an ``m x n`` matrix, ``dJ`` is
``m x n x N`` and the gradient has ``N`` entries (``N = 2n`` for the robot's joints).

Numerics
--------
Everything is computed from the thin SVD ``J = U S V^T`` instead of forming and inverting
``J J^T`` (whose condition number is the square of ``J``'s):

* ``mu_v = prod_i s_i`` and, by Jacobi's formula (scenario 1)
  ``d mu_v / dq_k = 1/2 mu_v tr(Gamma^-1 dGamma_k) = sum_i (prod_{j != i} s_j) u_i^T dJ_k v_i``
  -- the same number, without dividing by small singular values;
* ``rho^T (J J^T)^-1 rho = ||a||^2`` with ``a = S^-1 U^T rho`` and eq. grad_mu becomes
  ``d mu^d / dq_k = ||a||^-3 y^T dJ_k z`` with ``y = (J J^T)^-1 rho = U S^-1 a`` and
  ``z = J^T y = V a`` (``y^T dGamma_k y = 2 y^T dJ_k z``), evaluated on ``J / s_max`` so that
  nothing overflows.

Singular matrices
-----------------
``J J^T`` is treated as singular when ``s_min <= rtol * s_max`` (default ``rtol = max(m, n) *
machine epsilon``, NumPy's rank tolerance) or ``J = 0``. Then every index here returns value
``0.0`` and, when derivatives are given, a **zero gradient** (never NaN, never an error):
the indices are not differentiable there, and since ``mu >= 0`` attains its minimum 0, the
zero vector is a (Clarke) subgradient. For the oriented indices 0 is the limit for every
direction ``rho`` with a component out of the range of ``J``. A caller that needs to escape a
singularity must therefore not rely on this gradient (use damping, e.g. DLS).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ctrqp import ellipsoids
from ctrqp.errors import ConfigurationError

__all__ = ["IndexValue", "body_vmi", "cmi", "oriented_cmi", "oriented_vmi", "vmi"]


class IndexValue(NamedTuple):
    """A performance index and its gradient.

    ``value`` is the index (float, ``>= 0``); ``gradient`` is ``d value / d q`` (shape
    ``(N,)``, the last axis of the derivative array given) or ``None`` when no derivatives
    were passed.
    """

    value: float
    gradient: np.ndarray | None


# --------------------------------------------------------------------------- validation
def _matrix(M: ArrayLike, name: str) -> np.ndarray:
    try:
        arr = np.asarray(M, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"{name} must be a real 2-D array: {exc}") from None
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ConfigurationError(f"{name} must be a non-empty 2-D array, got shape {arr.shape}")
    if arr.shape[0] > arr.shape[1]:
        raise ConfigurationError(
            f"{name} is {arr.shape[0]} x {arr.shape[1]}: with more rows than columns "
            f"{name} {name}^T is singular for every q and the index is identically 0; pass a "
            "row selection with at most as many rows as columns")
    if not np.isfinite(arr).all():
        raise ConfigurationError(f"{name} has non-finite entries: {arr}")
    return arr


def _derivative(dM: ArrayLike, shape: tuple[int, int], name: str) -> np.ndarray:
    try:
        arr = np.asarray(dM, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"{name} must be a real 3-D array: {exc}") from None
    if arr.ndim != 3 or arr.shape[:2] != shape:
        raise ConfigurationError(
            f"{name} must have shape {shape} + (N,) with the derivative variable last (like "
            f"dJ[:, :, k] = dJ/dq_k), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ConfigurationError(f"{name} has non-finite entries")
    return arr


def _direction(rho: ArrayLike, m: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(rho, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"{name} must be a real vector: {exc}") from None
    if arr.shape != (m,):
        raise ConfigurationError(
            f"{name} must be a vector of {m} entries (one per matrix row), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ConfigurationError(f"{name} has non-finite entries: {arr}")
    norm = float(np.linalg.norm(arr))
    if not norm > 0.0:
        raise ConfigurationError(f"{name} is the zero vector: a direction is needed")
    return arr / norm


def _rtol(rtol: float | None, shape: tuple[int, int]) -> float:
    if rtol is None:
        return max(shape) * float(np.finfo(np.float64).eps)
    rtol = float(rtol)
    if not (np.isfinite(rtol) and 0.0 <= rtol < 1.0):
        raise ConfigurationError(f"rtol must be a finite number in [0, 1), got {rtol}")
    return rtol


def _check_value(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise ConfigurationError(f"{what} overflows ({value}): rescale the matrix")
    return float(value)


# --------------------------------------------------------------------------- kernels
_NO_DERIVATIVE = np.zeros((0, 0, 0))


def _index_value(value: float, grad: np.ndarray, singular: bool, with_gradient: bool,
                 what: str) -> IndexValue:
    """A kernel's answer as an :class:`IndexValue` (0 and a zero gradient where singular),
    overflow of the value or the gradient reported."""
    if singular:
        return IndexValue(0.0, grad if with_gradient else None)
    value = _check_value(value, what)
    if not with_gradient:
        return IndexValue(value, None)
    if not math.isfinite(grad.sum()) and not np.isfinite(grad).all():  # the sum: cheaper
        raise ConfigurationError(f"the gradient of {what} overflows: rescale the matrix")
    return IndexValue(value, grad)


def _volume(M: np.ndarray, dM: np.ndarray | None, rtol: float, what: str) -> IndexValue:
    """``sqrt(det(M M^T))`` and its gradient (:func:`ctrqp.ellipsoids.volume`)."""
    value, grad, singular = ellipsoids.volume(
        M, _NO_DERIVATIVE.reshape(*M.shape, 0) if dM is None else dM, rtol)
    return _index_value(value, grad, singular, dM is not None, what)


def _direction_derivative(drho: ArrayLike | None, dM: np.ndarray | None, m: int,
                          name: str) -> np.ndarray | None:
    """``drho`` (``m x N``, ``drho[:, k] = d rho / dq_k``) checked against ``dM``."""
    if drho is None:
        return None
    if dM is None:
        raise ConfigurationError(f"{name} needs the matrix derivative as well")
    try:
        arr = np.asarray(drho, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"{name} must be a real 2-D array: {exc}") from None
    if arr.shape != (m, dM.shape[2]):
        raise ConfigurationError(f"{name} must have shape {(m, dM.shape[2])} (one column per "
                                 f"derivative variable), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ConfigurationError(f"{name} has non-finite entries")
    return arr


def _oriented(M: np.ndarray, dM: np.ndarray | None, rho: np.ndarray, rtol: float,
              what: str, drho: np.ndarray | None = None) -> IndexValue:
    """``[rho^T (M M^T)^-1 rho]^-1/2`` and its gradient (eq. grad_mu), plus the term
    ``-mu^3 rho^T (M M^T)^-1 drho_k`` of a direction that moves with ``q``
    (:func:`ctrqp.ellipsoids.extent`)."""
    dMk = _NO_DERIVATIVE.reshape(*M.shape, 0) if dM is None else dM
    value, grad, singular = ellipsoids.extent(
        M, dMk, rho, np.zeros((M.shape[0], dMk.shape[2])) if drho is None else drho, rtol)
    return _index_value(value, grad, singular, dM is not None, what)


# --------------------------------------------------------------------------- public API
def vmi(J: ArrayLike, dJ: ArrayLike | None = None, *, w: ArrayLike | None = None,
        dw: ArrayLike | None = None, rtol: float | None = None) -> IndexValue:
    """Velocity manipulability index ``mu_v = sqrt(det(J W^-1 J^T))`` and its gradient.

    Without ``w`` this is eq. velo_manipul_def, the volume measure of the VME (eq. VME_def).
    With ``w`` (the diagonal of a positive-definite weight ``W``, e.g.
    :func:`ctrqp.weights.joint_limit_weights`) the index is that of the weighted Jacobian
    ``J_w = J W^-1/2`` of Section IV-B, scenario 1.

    ``dJ`` (``m x n x N``, ``dJ[:, :, k] = dJ/dq_k``) gives the gradient by Jacobi's formula
    (scenario 1): ``d mu / dq_k = 1/2 mu tr(Gamma^-1 dGamma_k)``, ``Gamma = J_w J_w^T``.
    The paper writes ``dGamma_k = dJ_k W^-1 J^T + J W^-1 dJ_k^T``, i.e. it treats ``W`` as
    constant. Pass ``dw`` (``n x N``, ``dw[i, k] = d W_ii / d q_k``, e.g.
    :func:`ctrqp.weights.joint_limit_weights_derivative`) to include the term
    ``J d(W^-1)_k J^T`` as well and get the exact gradient of ``q -> mu_v(J(q), W(q))``;
    with ``dw=None`` the weights are held constant (the paper's formula).

    Returns ``IndexValue(value, gradient)`` (gradient ``None`` without ``dJ``). A singular
    ``J W^-1 J^T`` gives ``value = 0`` and a zero gradient (see the module notes).
    Raises :class:`ConfigurationError` for invalid shapes, non-finite input, non-positive
    weights, ``dw`` without ``w`` or ``dJ``, or ``J`` with more rows than columns.
    """
    J = _matrix(J, "J")
    m, n = J.shape
    dJ = None if dJ is None else _derivative(dJ, (m, n), "dJ")
    if w is None:
        if dw is not None:
            raise ConfigurationError("dw (the derivative of the weights) was given without w")
        return _volume(J, dJ, _rtol(rtol, J.shape), "the VMI")
    try:
        w = np.asarray(w, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"w must be a real vector: {exc}") from None
    if w.shape != (n,):
        raise ConfigurationError(
            f"w must be the diagonal of W, a vector of {n} entries (one per column of J), got "
            f"shape {w.shape}")
    if not np.isfinite(w).all() or not (w > 0.0).all():
        raise ConfigurationError(f"w must be finite and > 0 (W positive definite), got {w}")
    if dJ is None:
        if dw is not None:
            raise ConfigurationError("dw was given without dJ: the gradient needs dJ")
        return _volume(J / np.sqrt(w), None, _rtol(rtol, J.shape), "the weighted VMI")
    if dw is None:
        dw = np.zeros((n, dJ.shape[2]))  # W held constant
    else:
        try:
            dw = np.asarray(dw, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"dw must be a real 2-D array: {exc}") from None
        if dw.shape != (n, dJ.shape[2]):
            raise ConfigurationError(
                f"dw must have shape {(n, dJ.shape[2])} (dw[i, k] = dW_ii/dq_k, matching "
                f"dJ), got {dw.shape}")
        if not np.isfinite(dw).all():
            raise ConfigurationError("dw has non-finite entries")
    Jw, dJw = ellipsoids.weighted(J, dJ, w, dw)
    return _volume(Jw, dJw, _rtol(rtol, J.shape), "the weighted VMI")


def cmi(C: ArrayLike, dC: ArrayLike | None = None, *, rtol: float | None = None) -> IndexValue:
    """Compliance manipulability index ``mu_c = sqrt(det(C C^T))`` (the CMI after eq. CME_def).

    ``C`` is the compliance (6 x 6, columns for the wrench ``[F, L]``) or any selection of it,
    e.g. ``Cp`` (3 x 6) or ``Cp[:, :3]``; ``dC[:, :, k] = dC/dq_k``. Gradient by Jacobi's
    formula as for :func:`vmi`; singular ``C C^T`` gives 0 and a zero gradient.
    """
    C = _matrix(C, "C")
    dC = None if dC is None else _derivative(dC, C.shape, "dC")
    return _volume(C, dC, _rtol(rtol, C.shape), "the CMI")


def oriented_vmi(J: ArrayLike, rho: ArrayLike, dJ: ArrayLike | None = None, *,
                 drho: ArrayLike | None = None, rtol: float | None = None) -> IndexValue:
    """Oriented VMI ``mu^d_v(q, rho) = [rho^T (J J^T)^-1 rho]^-1/2`` (eq. oriented_VMI).

    The distance from the centre of the velocity manipulability ellipsoid to its surface
    along ``rho``: the task-space speed along ``rho`` per unit joint speed. ``rho`` (one entry
    per row of ``J``) is normalised; a zero ``rho`` is an error. The gradient is eq.
    grad_mu, ``1/2 (rho^T G^-1 rho)^-3/2 rho^T G^-1 dG_k G^-1 rho`` with ``G = J J^T``,
    ``dG_k = dJ_k J^T + J dJ_k^T``, which holds ``rho`` fixed. Where the direction itself
    depends on the configuration (the closest-point direction of scenario 2, see
    :meth:`ctrqp.scene.Contact.rho_derivative`), pass its derivative ``drho`` (``m x N``,
    ``drho[:, k] = d rho / dq_k`` of the unit direction, with ``dJ``): the gradient then adds
    ``-mu^3 rho^T (J J^T)^-1 drho_k`` and is that of ``q -> mu^d_v(J(q), rho(q))``.
    Singular ``J J^T`` gives 0 and a zero gradient.
    """
    J = _matrix(J, "J")
    rho = _direction(rho, J.shape[0], "rho")
    dJ = None if dJ is None else _derivative(dJ, J.shape, "dJ")
    drho = _direction_derivative(drho, dJ, J.shape[0], "drho")
    return _oriented(J, dJ, rho, _rtol(rtol, J.shape), "the oriented VMI", drho)


def oriented_cmi(C: ArrayLike, nu: ArrayLike, dC: ArrayLike | None = None, *,
                 rtol: float | None = None) -> IndexValue:
    """Oriented compliance ``mu^d_c(q, nu) = [nu^T (C C^T)^-1 nu]^-1/2`` (eq.
    compliance_definition), the CME's extent along the load direction ``nu``.

    ``C`` may be a selection such as ``Cp[:, :3]`` (tip displacement per tip force, the
    scenario-3 quantity for a force load); ``nu`` has one entry per row of ``C`` and is
    normalised. Gradient "similar to eq. grad_mu", with ``dC[:, :, k] = dC/dq_k``. Minimise
    it (negative gain) to stiffen the robot along ``nu``.
    """
    C = _matrix(C, "C")
    nu = _direction(nu, C.shape[0], "nu")
    dC = None if dC is None else _derivative(dC, C.shape, "dC")
    return _oriented(C, dC, nu, _rtol(rtol, C.shape), "the oriented compliance")


def body_vmi(Js: Sequence[ArrayLike] | np.ndarray, rhos: Sequence[ArrayLike] | np.ndarray,
             c: ArrayLike, dJs: Sequence[ArrayLike] | np.ndarray | None = None, *,
             drhos: Sequence[ArrayLike | None] | None = None,
             rtol: float | None = None) -> IndexValue:
    """Weighted whole-body VMI ``mu_o = sum_j c_j mu^d_{j,v}(q, rho_j)`` (eq. body_manipul).

    ``Js[j]`` is the Jacobian of the ``j``-th point of interest (e.g. ``kin.point_Jp[j]``),
    ``rhos[j]`` its desired direction, ``c[j] >= 0`` its weight, ``dJs[j]`` the derivative
    (e.g. ``kin.point_dJp[j]``). Stacked arrays (``p x m x n`` etc.) work as well as lists.
    The gradient is ``sum_j c_j`` times eq. grad_mu; ``drhos[j]`` (``None`` or the
    direction's derivative, see :func:`oriented_vmi`) adds the term of a moving direction.
    At least one point is required.
    """
    try:
        p = len(Js)
    except TypeError:
        raise ConfigurationError("Js must be a sequence of Jacobians (one per point)") from None
    if p == 0:
        raise ConfigurationError("body_vmi needs at least one point of interest")
    try:
        c = np.asarray(c, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"c must be a real vector: {exc}") from None
    if c.shape != (p,):
        raise ConfigurationError(f"c must have one weight per point ({p}), got shape {c.shape}")
    if not np.isfinite(c).all() or np.any(c < 0.0):
        raise ConfigurationError(f"the weights c must be finite and >= 0, got {c}")
    for name, seq in (("rhos", rhos), ("dJs", dJs), ("drhos", drhos)):
        if seq is None:
            continue
        try:
            count = len(seq)
        except TypeError:
            raise ConfigurationError(f"{name} must be a sequence (one entry per point)") from None
        if count != p:
            what = "directions" if name == "rhos" else "derivatives"
            raise ConfigurationError(f"{name} has {count} {what} for {p} Jacobians")
    value = 0.0
    grad = None
    ncols = None
    for j in range(p):
        J = _matrix(Js[j], f"Js[{j}]")
        if ncols is None:
            ncols = J.shape[1]
        elif J.shape[1] != ncols:
            raise ConfigurationError(
                f"Js[{j}] has {J.shape[1]} columns, Js[0] has {ncols}: all points must use "
                "the same joints")
        rho = _direction(rhos[j], J.shape[0], f"rhos[{j}]")
        dJ = None if dJs is None else _derivative(dJs[j], J.shape, f"dJs[{j}]")
        if dJ is not None and grad is not None and dJ.shape[2] != grad.shape[0]:
            raise ConfigurationError(
                f"dJs[{j}] has {dJ.shape[2]} derivative variables, dJs[0] has {grad.shape[0]}")
        drho = None if drhos is None else _direction_derivative(drhos[j], dJ, J.shape[0],
                                                                 f"drhos[{j}]")
        mu = _oriented(J, dJ, rho, _rtol(rtol, J.shape), f"the oriented VMI of point {j}", drho)
        value += c[j] * mu.value
        if mu.gradient is not None:
            grad = c[j] * mu.gradient if grad is None else grad + c[j] * mu.gradient
    return IndexValue(_check_value(value, "the body VMI"), grad)
