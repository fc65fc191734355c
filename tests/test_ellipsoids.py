"""The numba kernels of the ellipsoid measures against the textbook formulas (determinants and
inverses of ``M M^T``) and central differences."""

from __future__ import annotations

import numpy as np
import pytest

from ctrqp import ellipsoids

RTOL = 1e-15


def _path(seed: int, m: int = 3, n: int = 6):
    """A smooth matrix path ``M(x) = M0 + sum_k x_k M_k + x_k^2 M2_k`` and its derivative at 0."""
    rng = np.random.default_rng(seed)
    M0, Mk, M2 = rng.normal(size=(m, n)), rng.normal(size=(4, m, n)), rng.normal(size=(4, m, n))

    def at(x):
        return M0 + np.einsum("k,kab->ab", x, Mk) + np.einsum("k,kab->ab", x**2, M2)

    return at, np.moveaxis(Mk, 0, -1)  # dM[:, :, k] = M_k at x = 0


def _central(f, k: int, h: float = 1e-6) -> float:
    e = np.zeros(4)
    e[k] = h
    return (f(e) - f(-e)) / (2 * h)


@pytest.mark.parametrize("seed", range(4))
def test_volume_is_the_root_determinant_with_its_gradient(seed):
    at, dM = _path(seed)
    value, grad, singular = ellipsoids.volume(at(np.zeros(4)), dM, RTOL)
    det = lambda x: np.sqrt(np.linalg.det(at(x) @ at(x).T))  # noqa: E731
    assert not singular
    assert value == pytest.approx(det(np.zeros(4)), rel=1e-12)
    fd = [_central(det, k) for k in range(4)]
    np.testing.assert_allclose(grad, fd, rtol=1e-7, atol=1e-9 * abs(value))


@pytest.mark.parametrize("seed", range(4))
def test_extent_is_the_inverse_quadratic_form_with_its_gradient(seed):
    at, dM = _path(seed)
    rng = np.random.default_rng(100 + seed)
    r0, r1 = rng.normal(size=3), rng.normal(size=(3, 4))

    def rho(x):
        r = r0 + r1 @ x
        return r / np.linalg.norm(r)

    def formula(x):
        G = at(x) @ at(x).T
        return 1.0 / np.sqrt(rho(x) @ np.linalg.solve(G, rho(x)))

    drho = np.column_stack([_central(rho, k) for k in range(4)])
    zero = np.zeros(4)
    fixed, gfixed, _ = ellipsoids.extent(at(zero), dM, rho(zero), np.zeros((3, 4)), RTOL)
    moving, gmoving, singular = ellipsoids.extent(at(zero), dM, rho(zero), drho, RTOL)
    assert not singular and fixed == moving
    assert fixed == pytest.approx(formula(zero), rel=1e-12)
    held = lambda x: 1.0 / np.sqrt(rho(zero) @ np.linalg.solve(at(x) @ at(x).T, rho(zero)))  # noqa: E731
    np.testing.assert_allclose(gfixed, [_central(held, k) for k in range(4)], rtol=1e-6)
    np.testing.assert_allclose(gmoving, [_central(formula, k) for k in range(4)], rtol=1e-6)


def test_singular_matrices_give_zero_and_a_zero_gradient():
    M = np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0]])  # rank 1
    dM = np.ones((2, 3, 2))
    for value, grad, singular in (ellipsoids.volume(M, dM, RTOL),
                                  ellipsoids.extent(M, dM, np.array([1.0, 0.0]),
                                                    np.zeros((2, 2)), RTOL),
                                  ellipsoids.volume(np.zeros((2, 3)), dM, RTOL)):
        assert singular and value == 0.0
        np.testing.assert_array_equal(grad, np.zeros(2))


def test_value_alone_with_no_derivative_variable():
    M = np.random.default_rng(0).normal(size=(3, 6))
    value, grad, _ = ellipsoids.volume(M, np.zeros((3, 6, 0)), RTOL)
    assert grad.shape == (0,) and value == pytest.approx(np.sqrt(np.linalg.det(M @ M.T)))


def test_weighted_jacobian_and_its_derivative():
    rng = np.random.default_rng(3)
    J0, J1 = rng.normal(size=(3, 6)), rng.normal(size=(3, 6))
    w0, w1 = 1.0 + rng.random(6), rng.normal(size=6)
    Jw, dJw = ellipsoids.weighted(J0, J1[:, :, None], w0, w1[:, None])
    scaled = lambda x: (J0 + x * J1) / np.sqrt(w0 + x * w1)  # noqa: E731
    np.testing.assert_allclose(Jw, scaled(0.0), rtol=1e-15)
    np.testing.assert_allclose(dJw[:, :, 0], (scaled(1e-6) - scaled(-1e-6)) / 2e-6, rtol=1e-7,
                               atol=1e-9)
