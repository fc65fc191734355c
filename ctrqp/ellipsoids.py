"""Numba kernels of the manipulability ellipsoids' measures and their gradients.

The numerics of :mod:`ctrqp.manipulability` (see its notes), on checked input: everything
from the thin SVD ``M = U S V^T``, no division by small singular values.

* :func:`volume`: ``prod_i s_i = sqrt(det(M M^T))`` and, by Jacobi's formula,
  ``d/dq_k = sum_i (prod_{j != i} s_j) u_i^T dM_k v_i`` (eqs. velo_manipul_def, CME_def);
* :func:`extent`: ``[rho^T (M M^T)^-1 rho]^-1/2`` and eq. grad_mu, ``||a||^-3 y^T dM_k z``
  with ``a = S^-1 U^T rho``, ``y = U S^-1 a``, ``z = V a`` on ``M / s_max`` (eqs.
  oriented_VMI, compliance_definition), plus ``-mu^3 rho^T (M M^T)^-1 drho_k`` of a moving
  direction;
* :func:`weighted`: ``J W^-1/2`` and its derivative with ``dW`` (Section IV-B, scenario 1).

The derivative arrays carry the differentiation variable last (``dM[:, :, k]``); pass one
with no such variable (``m x n x 0``) for the value alone. ``singular`` is true where
``s_min <= rtol s_max`` or ``M = 0``: the value is then 0 and the gradient zero. Small
arrays, so the loops are plain: a call on a 3 x 6 Jacobian with its 6 derivatives takes about
7 us, SVD included (NumPy's SVD call alone took 14-23 us).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["extent", "volume", "weighted"]


@njit(cache=True)
def _singular(s: np.ndarray, rtol: float) -> bool:
    return not s[0] > 0.0 or s[s.shape[0] - 1] <= rtol * s[0]


@njit(cache=True)
def volume(M: np.ndarray, dM: np.ndarray, rtol: float) -> tuple[float, np.ndarray, bool]:
    """``(sqrt(det(M M^T)), its gradient, singular)``; see the module notes."""
    m, n = M.shape
    grad = np.zeros(dM.shape[2])
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    if _singular(s, rtol):
        return 0.0, grad, True
    value = 1.0
    for i in range(m):
        value *= s[i]
    others = np.ones(m)  # prod_{j != i} s_j without division
    for i in range(m):
        for j in range(m):
            if j != i:
                others[i] *= s[j]
    for a in range(m):
        for b in range(n):
            K = 0.0  # d mu / d M_ab
            for i in range(m):
                K += U[a, i] * others[i] * Vt[i, b]
            for k in range(grad.shape[0]):
                grad[k] += K * dM[a, b, k]
    return value, grad, False


@njit(cache=True)
def extent(M: np.ndarray, dM: np.ndarray, rho: np.ndarray, drho: np.ndarray,
           rtol: float) -> tuple[float, np.ndarray, bool]:
    """``([rho^T (M M^T)^-1 rho]^-1/2, its gradient, singular)`` for a unit ``rho``;
    ``drho`` (``m x N``, zeros for a fixed direction) adds the moving direction's term."""
    m, n = M.shape
    grad = np.zeros(dM.shape[2])
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    if _singular(s, rtol):
        return 0.0, grad, True
    scale = s[0]
    sn = s / scale  # in (rtol, 1]
    a = (U.T @ rho) / sn
    na = np.sqrt(a @ a)  # >= 1 since |rho| = 1 and sn <= 1
    value = scale / na
    if grad.shape[0] == 0:
        return value, grad, False
    y = U @ (a / sn)  # (M_n M_n^T)^-1 rho
    z = Vt.T @ a  # M_n^T y
    c = 1.0 / na**3
    for i in range(m):
        for j in range(n):
            f = c * y[i] * z[j]
            for k in range(grad.shape[0]):
                grad[k] += f * dM[i, j, k]
    for i in range(m):
        for k in range(grad.shape[0]):
            grad[k] -= scale * c * y[i] * drho[i, k]
    return value, grad, False


@njit(cache=True)
def weighted(J: np.ndarray, dJ: np.ndarray, w: np.ndarray,
             dw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``J W^-1/2`` and its derivative ``dJ W^-1/2 + J d(W^-1/2)``, ``d(W^-1/2)_ii / dq_k =
    -1/2 w_i^-3/2 dw[i, k]`` (``dw`` zeros to hold ``W`` constant, the paper's formula)."""
    m, n = J.shape
    Jw = np.empty((m, n))
    dJw = np.empty(dJ.shape)
    for b in range(n):
        root = np.sqrt(w[b])
        f = 0.5 / (w[b] * root)
        for a in range(m):
            Jw[a, b] = J[a, b] / root
            for k in range(dJ.shape[2]):
                dJw[a, b, k] = dJ[a, b, k] / root - J[a, b] * (dw[b, k] * f)
    return Jw, dJw
