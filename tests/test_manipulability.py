"""Manipulability indices (VMI, CMI, oriented, body, weighted) and their analytic gradients.

Every gradient is checked against central differences of the index itself: on a synthetic
smooth J(q) with a known dJ/dq (many random cases, fast) and on the paper robot (loaded and
unloaded, curved sections overlapping, derivatives from ``kin.dJ`` etc.).
"""

from __future__ import annotations

import numpy as np
import pytest

from ctrqp.errors import ConfigurationError
from ctrqp.manipulability import IndexValue, body_vmi, cmi, oriented_cmi, oriented_vmi, vmi
from ctrqp.weights import joint_limit_weights, joint_limit_weights_derivative


# --------------------------------------------------------------------------- synthetic J(q)
class Family:
    """``J(q) = A0 + sum_k sin(q_k) A_k + q_k^2 B_k / 2`` (m x n, N variables) and weights
    ``w_i(q) = 1 + exp(c_i . q)``, with exact derivatives."""

    def __init__(self, rng: np.random.Generator, m: int, n: int, N: int):
        U, _ = np.linalg.qr(rng.normal(size=(m, m)))
        V, _ = np.linalg.qr(rng.normal(size=(n, n)))
        s = rng.uniform(0.5, 2.0, size=m)  # well conditioned at q = 0
        self.A0 = (U * s) @ V[:, :m].T
        self.A = 0.3 * rng.normal(size=(N, m, n))
        self.B = 0.2 * rng.normal(size=(N, m, n))
        self.c = 0.5 * rng.normal(size=(n, N))

    def J(self, q):
        return (self.A0 + np.einsum("k,kab->ab", np.sin(q), self.A)
                + 0.5 * np.einsum("k,kab->ab", q**2, self.B))

    def dJ(self, q):
        return np.einsum("k,kab->abk", np.cos(q), self.A) + np.einsum("k,kab->abk", q, self.B)

    def w(self, q):
        return 1.0 + np.exp(self.c @ q)

    def dw(self, q):
        return np.exp(self.c @ q)[:, None] * self.c


def central(f, q, h=1e-6):
    g = np.empty(len(q))
    for k in range(len(q)):
        e = np.zeros(len(q))
        e[k] = h
        g[k] = (f(q + e) - f(q - e)) / (2 * h)
    return g


def assert_gradient(analytic, fd, rtol):
    assert analytic is not None and np.all(np.isfinite(analytic))
    err = np.linalg.norm(analytic - fd)
    assert err <= rtol * np.linalg.norm(fd) + 1e-300, (
        f"gradient off by {err / np.linalg.norm(fd):.2e} (relative)\nanalytic {analytic}\n"
        f"fd       {fd}")


SHAPES = [(1, 1, 1), (1, 3, 2), (2, 2, 3), (2, 5, 4), (3, 3, 6), (3, 6, 6), (4, 6, 5),
          (6, 6, 6)]


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("m, n, N", SHAPES)
def test_synthetic_gradients(m, n, N, seed):
    rng = np.random.default_rng(1000 * seed + 10 * m + n)
    fam = Family(rng, m, n, N)
    q0 = 0.3 * rng.normal(size=N)
    J, dJ = fam.J(q0), fam.dJ(q0)
    rho = rng.normal(size=m)
    rtol = 1e-7

    assert_gradient(vmi(J, dJ).gradient, central(lambda q: vmi(fam.J(q)).value, q0), rtol)
    assert_gradient(cmi(J, dJ).gradient, central(lambda q: cmi(fam.J(q)).value, q0), rtol)
    assert_gradient(oriented_vmi(J, rho, dJ).gradient,
                    central(lambda q: oriented_vmi(fam.J(q), rho).value, q0), rtol)
    assert_gradient(oriented_cmi(J, rho, dJ).gradient,
                    central(lambda q: oriented_cmi(fam.J(q), rho).value, q0), rtol)
    # weighted VMI with W(q) re-evaluated in the differences: needs the dW/dq term
    w, dw = fam.w(q0), fam.dw(q0)
    full = vmi(J, dJ, w=w, dw=dw)
    fd = central(lambda q: vmi(fam.J(q), w=fam.w(q)).value, q0)
    assert_gradient(full.gradient, fd, rtol)
    # with dw=None the weights are held constant: the paper's formula
    frozen = vmi(J, dJ, w=w)
    assert_gradient(frozen.gradient, central(lambda q: vmi(fam.J(q), w=w).value, q0), rtol)
    assert frozen.value == full.value


@pytest.mark.parametrize("seed", range(10))
def test_synthetic_body_vmi(seed):
    rng = np.random.default_rng(seed)
    N = 6
    fams = [Family(rng, m, 6, N) for m in (3, 3, 6, 2)]
    rhos = [rng.normal(size=f.A0.shape[0]) for f in fams]
    c = rng.uniform(0.0, 2.0, size=len(fams))
    q0 = 0.3 * rng.normal(size=N)
    res = body_vmi([f.J(q0) for f in fams], rhos, c, [f.dJ(q0) for f in fams])
    fd = central(lambda q: body_vmi([f.J(q) for f in fams], rhos, c).value, q0)
    assert_gradient(res.gradient, fd, 1e-7)
    parts = [oriented_vmi(f.J(q0), r, f.dJ(q0)) for f, r in zip(fams, rhos, strict=True)]
    assert res.value == pytest.approx(sum(cj * p.value for cj, p in zip(c, parts, strict=True)),
                                      rel=1e-14)
    np.testing.assert_allclose(res.gradient,
                               sum(cj * p.gradient for cj, p in zip(c, parts, strict=True)),
                               rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("seed", range(6))
def test_synthetic_moving_direction(seed):
    """With ``drho`` the oriented VMI's gradient is that of ``q -> mu(J(q), rho(q))``; without
    it, that of a frozen ``rho`` (eq. grad_mu) -- and the two differ."""
    rng = np.random.default_rng(seed)
    fam = Family(rng, 3, 6, 6)
    r0, R = rng.normal(size=3), rng.normal(size=(3, 6))

    def rho(q):
        r = r0 + R @ np.sin(q)
        return r / np.linalg.norm(r)

    q0 = 0.3 * rng.normal(size=6)
    r = r0 + R @ np.sin(q0)
    dr = R * np.cos(q0)
    u = r / np.linalg.norm(r)
    drho = (dr - np.outer(u, u @ dr)) / np.linalg.norm(r)
    moving = oriented_vmi(fam.J(q0), rho(q0), fam.dJ(q0), drho=drho)
    assert_gradient(moving.gradient,
                    central(lambda q: oriented_vmi(fam.J(q), rho(q)).value, q0), 1e-7)
    frozen = oriented_vmi(fam.J(q0), rho(q0), fam.dJ(q0))
    assert np.linalg.norm(moving.gradient - frozen.gradient) > 1e-3 * np.linalg.norm(
        frozen.gradient)
    body = body_vmi([fam.J(q0), fam.J(q0)], [rho(q0), rho(q0)], [1.0, 0.5],
                    [fam.dJ(q0), fam.dJ(q0)], drhos=[drho, None])
    np.testing.assert_allclose(body.gradient, moving.gradient + 0.5 * frozen.gradient,
                               rtol=1e-13, atol=1e-15)


def test_bad_direction_derivative_raises():
    J, dJ, r = np.eye(3), np.zeros((3, 3, 6)), [1.0, 0.0, 0.0]
    for kwargs, match in [({"drho": np.zeros((3, 6))}, "needs the matrix derivative"),
                          ({"dJ": dJ, "drho": np.zeros((3, 5))}, r"shape \(3, 6\)"),
                          ({"dJ": dJ, "drho": np.full((3, 6), np.nan)}, "non-finite")]:
        with pytest.raises(ConfigurationError, match=match):
            oriented_vmi(J, r, **kwargs)
    with pytest.raises(ConfigurationError, match="drhos has 1"):
        body_vmi([J, J], [r, r], [1.0, 1.0], [dJ, dJ], drhos=[None])


@pytest.mark.parametrize("seed", range(10))
def test_matches_the_papers_explicit_formulas(seed):
    """Jacobi's formula (scenario 1, W constant) and eq. grad_mu written with inverses."""
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(3, 6))
    dJ = rng.normal(size=(3, 6, 6))
    w = rng.uniform(1.0, 5.0, size=6)
    Winv = np.diag(1.0 / w)
    G = J @ Winv @ J.T
    grad = [0.5 * np.linalg.det(G) ** -0.5 * np.linalg.det(G) * np.trace(
        np.linalg.inv(G) @ (dJ[:, :, k] @ Winv @ J.T + J @ Winv @ dJ[:, :, k].T))
        for k in range(6)]
    res = vmi(J, dJ, w=w)
    assert res.value == pytest.approx(np.sqrt(np.linalg.det(G)), rel=1e-12)
    np.testing.assert_allclose(res.gradient, grad, rtol=1e-10, atol=1e-12)

    rho = rng.normal(size=3)
    rho /= np.linalg.norm(rho)
    G = J @ J.T
    Gi = np.linalg.inv(G)
    x = rho @ Gi @ rho
    grad = [0.5 * x**-1.5 * rho @ Gi @ (dJ[:, :, k] @ J.T + J @ dJ[:, :, k].T) @ Gi @ rho
            for k in range(6)]
    res = oriented_vmi(J, rho, dJ)
    assert res.value == pytest.approx(x**-0.5, rel=1e-12)
    np.testing.assert_allclose(res.gradient, grad, rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------- closed forms
def test_closed_form_vmi_and_cmi():
    assert vmi([[2.0, 0.0, 0.0], [0.0, 3.0, 0.0]]).value == pytest.approx(6.0, rel=1e-15)
    assert vmi([[1.0, 1.0]]).value == pytest.approx(np.sqrt(2.0), rel=1e-15)
    assert vmi([[3.0, 1.0], [1.0, 2.0]]).value == pytest.approx(5.0, rel=1e-14)  # |det|
    assert vmi([[1.0, 2.0], [3.0, 4.0]]).value == pytest.approx(2.0, rel=1e-14)  # det = -2
    C = np.diag([1e-3, 2e-3, 3e-3, 10.0, 20.0, 30.0])
    assert cmi(C).value == pytest.approx(6e-9 * 6000.0, rel=1e-14)
    rng = np.random.default_rng(3)
    J = rng.normal(size=(3, 6))
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    assert vmi(Q @ J @ R).value == pytest.approx(vmi(J).value, rel=1e-13)
    assert vmi(J).value == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)), rel=1e-12)
    w = rng.uniform(0.5, 3.0, size=6)
    assert vmi(J, w=w).value == pytest.approx(vmi(J / np.sqrt(w)).value, rel=1e-14)
    assert vmi(J, w=w).value == pytest.approx(
        np.sqrt(np.linalg.det(J @ np.diag(1 / w) @ J.T)), rel=1e-12)


def test_closed_form_oriented():
    a = np.array([0.5, 2.0, 3.0])
    rng = np.random.default_rng(4)
    V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    J = np.hstack([np.diag(a), np.zeros((3, 3))]) @ V.T  # J J^T = diag(a^2)
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1.0
        assert oriented_vmi(J, e).value == pytest.approx(a[i], rel=1e-13)  # the semi-axis
        assert oriented_vmi(J, -7.0 * e).value == pytest.approx(a[i], rel=1e-13)  # normalised
        assert oriented_cmi(J, e).value == pytest.approx(a[i], rel=1e-13)
    rho = np.array([1.0, -2.0, 0.5])
    u = rho / np.linalg.norm(rho)
    expected = 1.0 / np.sqrt(np.sum(u**2 / a**2))  # ellipsoid radius along rho
    assert oriented_vmi(J, rho).value == pytest.approx(expected, rel=1e-13)
    # rotated ellipsoid: along the i-th left singular vector the radius is s_i
    U, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    assert oriented_vmi(U @ J, U[:, 1]).value == pytest.approx(a[1], rel=1e-13)
    # square invertible: 1 / |J^-1 rho|
    Js = rng.normal(size=(3, 3))
    assert oriented_vmi(Js, u).value == pytest.approx(
        1.0 / np.linalg.norm(np.linalg.solve(Js, u)), rel=1e-12)
    # a force-to-position compliance block, eq. compliance_definition
    Cp = np.diag([1e-3, 2e-3, 5e-4])
    assert oriented_cmi(Cp, [0.0, 0.0, -1.0]).value == pytest.approx(5e-4, rel=1e-13)


def test_gradient_is_none_without_derivatives():
    J = np.eye(3)
    for res in (vmi(J), cmi(J), oriented_vmi(J, [1, 0, 0]), oriented_cmi(J, [0, 1, 0]),
                vmi(J, w=np.ones(3)), body_vmi([J, J], [[1, 0, 0], [0, 0, 1]], [1.0, 0.5])):
        assert isinstance(res, IndexValue)
        assert isinstance(res.value, float) and res.gradient is None
    value, gradient = vmi(J, np.zeros((3, 3, 4)))  # a NamedTuple: unpacks
    assert value == 1.0 and gradient.shape == (4,)


def test_stacked_arrays_in_body_vmi():
    rng = np.random.default_rng(5)
    Js = rng.normal(size=(2, 3, 6))
    dJs = rng.normal(size=(2, 3, 6, 6))
    rhos = rng.normal(size=(2, 3))
    a = body_vmi(Js, rhos, [1.0, 2.0], dJs)
    b = body_vmi(list(Js), list(rhos), np.array([1.0, 2.0]), list(dJs))
    assert a.value == b.value
    np.testing.assert_array_equal(a.gradient, b.gradient)


# --------------------------------------------------------------------------- singular / extreme
def test_singular_gives_zero_and_zero_gradient():
    dJ = np.random.default_rng(6).normal(size=(2, 3, 5))
    for J in ([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0]], np.zeros((2, 3))):
        for res in (vmi(J, dJ), cmi(J, dJ), oriented_vmi(J, [1.0, 0.5], dJ),
                    oriented_cmi(J, [0.0, 1.0], dJ), vmi(J, dJ, w=np.ones(3), dw=np.ones((3, 5))),
                    body_vmi([J], [[1.0, 0.0]], [1.0], [dJ])):
            assert res.value == 0.0
            np.testing.assert_array_equal(res.gradient, np.zeros(5))
    # an explicit tolerance: condition number 10 counts as singular with rtol = 0.5
    J = np.diag([1.0, 0.1])
    assert vmi(J).value == pytest.approx(0.1)
    assert vmi(J, rtol=0.5).value == 0.0
    with pytest.raises(ConfigurationError, match="rtol"):
        vmi(J, rtol=2.0)


def test_near_singular_and_tiny_scales_stay_finite():
    rng = np.random.default_rng(7)
    dJ = rng.normal(size=(2, 3, 4))
    J = np.array([[1.0, 0.0, 0.0], [0.0, 1e-12, 0.0]])
    for res in (vmi(J, dJ), oriented_vmi(J, [1.0, 1.0], dJ)):
        assert 0.0 < res.value < 1e-11 and np.all(np.isfinite(res.gradient))
    # the oriented index is homogeneous of degree 1 in J: d mu is scale-free in J
    J0 = rng.normal(size=(2, 3))
    ref = oriented_vmi(J0, [1.0, 2.0], dJ)
    tiny = oriented_vmi(1e-200 * J0, [1.0, 2.0], dJ)
    assert tiny.value == pytest.approx(1e-200 * ref.value, rel=1e-12)
    np.testing.assert_allclose(tiny.gradient, ref.gradient, rtol=1e-12)
    res = vmi(1e-200 * J0, dJ)  # underflows to 0: finite, never NaN
    assert np.isfinite(res.value) and np.all(np.isfinite(res.gradient))
    with pytest.raises(ConfigurationError, match="overflow"):
        vmi(1e200 * rng.normal(size=(3, 6)))


# --------------------------------------------------------------------------- errors
@pytest.mark.parametrize("bad, match", [
    (np.array([1.0, 2.0]), "2-D"),
    (np.zeros((0, 3)), "non-empty"),
    (np.ones((3, 2)), "more rows than columns"),
    (np.array([[1.0, np.nan, 0.0]]), "non-finite"),
    (np.array([[1.0, np.inf, 0.0]]), "non-finite"),
    ([["a", "b"]], "real"),
])
def test_bad_matrix_raises(bad, match):
    for f in (lambda M: vmi(M), lambda M: cmi(M), lambda M: oriented_vmi(M, [1.0]),
              lambda M: oriented_cmi(M, [1.0])):
        with pytest.raises(ConfigurationError, match=match):
            f(bad)


def test_bad_derivative_raises():
    J = np.ones((2, 3)) + np.eye(2, 3)
    for dJ, match in [(np.zeros((2, 3)), "shape"), (np.zeros((3, 2, 6)), "shape"),
                      (np.full((2, 3, 6), np.nan), "non-finite")]:
        for f in (vmi, cmi):
            with pytest.raises(ConfigurationError, match=match):
                f(J, dJ)
        with pytest.raises(ConfigurationError, match=match):
            oriented_vmi(J, [1.0, 0.0], dJ)
        with pytest.raises(ConfigurationError, match=match):
            oriented_cmi(J, [1.0, 0.0], dJ)


def test_bad_weights_raise():
    J = np.ones((2, 3)) + np.eye(2, 3)
    dJ = np.zeros((2, 3, 6))
    cases = [
        (dict(w=np.ones(2)), "w must be the diagonal"),
        (dict(w=np.eye(3)), "w must be the diagonal"),
        (dict(w=[1.0, 0.0, 1.0]), "> 0"),
        (dict(w=[1.0, -1.0, 1.0]), "> 0"),
        (dict(w=[1.0, np.nan, 1.0]), "finite"),
        (dict(dw=np.zeros((3, 6))), "without w"),
        (dict(w=np.ones(3), dw=np.zeros((3, 5))), "dw must have shape"),
        (dict(w=np.ones(3), dw=np.full((3, 6), np.inf)), "non-finite"),
    ]
    for kwargs, match in cases:
        with pytest.raises(ConfigurationError, match=match):
            vmi(J, dJ, **kwargs)
    with pytest.raises(ConfigurationError, match="without dJ"):
        vmi(J, w=np.ones(3), dw=np.zeros((3, 6)))


def test_bad_direction_raises():
    J = np.eye(3)
    for rho, match in [([0.0, 0.0, 0.0], "zero vector"), ([1.0, 0.0], "3 entries"),
                       ([np.nan, 1.0, 0.0], "non-finite"), (np.eye(3), "3 entries")]:
        with pytest.raises(ConfigurationError, match=match):
            oriented_vmi(J, rho)
        with pytest.raises(ConfigurationError, match=match):
            oriented_cmi(J, rho)


def test_bad_body_vmi_raises():
    J = np.eye(3)
    dJ = np.zeros((3, 3, 6))
    r = [1.0, 0.0, 0.0]
    cases = [
        (([], [], []), "at least one"),
        (([J, J], [r], [1.0, 1.0]), "rhos has 1"),
        (([J, J], [r, r], [1.0]), "one weight per point"),
        (([J, J], [r, r], [1.0, -1.0]), ">= 0"),
        (([J, J], [r, r], [1.0, np.nan]), "finite"),
        (([J, np.eye(3, 4)], [r, r], [1.0, 1.0]), "columns"),
        (([J, J], [r, [0.0, 0.0, 0.0]], [1.0, 1.0]), r"rhos\[1\] is the zero"),
        (([J, J], [r, r], [1.0, 1.0], [dJ]), "dJs has 1"),
        (([J, J], [r, r], [1.0, 1.0], [dJ, np.zeros((3, 3, 5))]), "derivative variables"),
        (([J[0]], [r], [1.0]), r"Js\[0\]"),
    ]
    for args, match in cases:
        with pytest.raises(ConfigurationError, match=match):
            body_vmi(*args)


# --------------------------------------------------------------------------- the paper robot
# Curved sections overlap (torsional coupling, non-zero Hessian entries); exposed lengths and
# body points are chosen off the round values so that no integration segment of the core's
# fixed grid sits at a step-count change within the stencil.
CONFIGS = {
    "overlap-a": dict(alpha=[0.3, 2.0, -1.0], gamma=[0.0251, 0.0203, 0.0752]),
    "overlap-b": dict(alpha=[1.0, -0.5, 2.5], gamma=[0.0312, 0.0347, 0.0523]),
}
LOADS = {
    "unloaded": None,
    "force": [0.1, -0.15, 0.2, 0.0, 0.0, 0.0],
    "force+moment": [0.2, 0.1, -0.25, 0.001, -0.002, 0.0],
}
POINTS = [0.0623, 0.0897]
H = 1e-5
RTOL = 1e-5
RHO = np.array([1.0, -2.0, 0.5])
NU = np.array([0.0, 0.0, -1.0])

_CACHE: dict = {}



def stencil(robot, config, load):
    """Base kinematics and kinematics at ``q + j h e_k`` (``j = +-1, +-2``), warm-started."""
    key = (config, load)
    if key not in _CACHE:
        q = robot.q_from(**CONFIGS[config])
        wrench = LOADS[load]
        kin = robot.kinematics(q, wrench, hessians=True, points=POINTS)
        steps = {}
        for k in range(robot.dof):
            for j in (-2, -1, 1, 2):
                dq = np.zeros(robot.dof)
                dq[k] = j * H
                steps[k, j] = robot.kinematics(q + dq, wrench, hessians=True, points=POINTS,
                                               guess=kin.shape)
        _CACHE[key] = (kin, steps)
    return _CACHE[key]


def fd4(f, steps, nq):
    """Fourth-order central difference: truncation below the shooting solver's noise."""
    return np.array([(8.0 * (f(steps[k, 1]) - f(steps[k, -1]))
                      - (f(steps[k, 2]) - f(steps[k, -2]))) / (12.0 * H) for k in range(nq)])


def _weighted(robot, kin, deriv):
    w = joint_limit_weights(robot, kin.q)
    if not deriv:
        return vmi(kin.Jp, w=w)
    return vmi(kin.Jp, kin.dJp, w=w, dw=joint_limit_weights_derivative(robot, kin.q))


INDICES = {
    "vmi(Jp)": lambda r, k, d: vmi(k.Jp, k.dJp if d else None),
    "vmi(J)": lambda r, k, d: vmi(k.J, k.dJ if d else None),
    "vmi(J[3:]) angular": lambda r, k, d: vmi(k.J[3:], k.dJ[3:] if d else None),
    "weighted vmi(Jp)": _weighted,
    "cmi(C)": lambda r, k, d: cmi(k.C, k.dC if d else None),
    "cmi(Cp[:, :3])": lambda r, k, d: cmi(k.Cp[:, :3], k.dCp[:, :3] if d else None),
    "oriented_vmi(Jp)": lambda r, k, d: oriented_vmi(k.Jp, RHO, k.dJp if d else None),
    "oriented_vmi(J)": lambda r, k, d: oriented_vmi(k.J, [1, 0, 0, 0, 1, 0],
                                                    k.dJ if d else None),
    "oriented_vmi(point)": lambda r, k, d: oriented_vmi(k.point_Jp[0], NU,
                                                        k.point_dJp[0] if d else None),
    "oriented_cmi(Cp[:, :3])": lambda r, k, d: oriented_cmi(k.Cp[:, :3], NU,
                                                            k.dCp[:, :3] if d else None),
    "oriented_cmi(C)": lambda r, k, d: oriented_cmi(k.C, [0, 0, 1, 0, 0, 0],
                                                    k.dC if d else None),
    "body_vmi(points + tip)": lambda r, k, d: body_vmi(
        [k.point_Jp[0], k.point_Jp[1], k.Jp], [RHO, NU, [0.0, 1.0, 0.0]], [1.0, 2.0, 0.5],
        [k.point_dJp[0], k.point_dJp[1], k.dJp] if d else None),
}


@pytest.mark.parametrize("load", list(LOADS))
@pytest.mark.parametrize("config", list(CONFIGS))
def test_robot_derivative_data_is_consistent(robot, config, load):
    """Precondition of the index tests: the Hessians agree with differences of J, C."""
    kin, steps = stencil(robot, config, load)
    for name, deriv in [("J", "dJ"), ("Jp", "dJp"), ("C", "dC"), ("Cp", "dCp"),
                        ("point_Jp", "point_dJp")]:
        fd = fd4(lambda kk, a=name: getattr(kk, a), steps, robot.dof)  # (nq, ...)
        an = np.moveaxis(getattr(kin, deriv), -1, 0)
        err = np.abs(fd - an).max() / np.abs(an).max()
        assert err < RTOL, f"kin.{deriv} disagrees with differences of kin.{name}: {err:.2e}"


@pytest.mark.parametrize("index", list(INDICES))
@pytest.mark.parametrize("load", list(LOADS))
@pytest.mark.parametrize("config", list(CONFIGS))
def test_robot_gradients(robot, config, load, index):
    kin, steps = stencil(robot, config, load)
    f = INDICES[index]
    res = f(robot, kin, True)
    assert res.value > 0.0
    fd = fd4(lambda kk: f(robot, kk, False).value, steps, robot.dof)
    assert_gradient(res.gradient, fd, RTOL)


@pytest.mark.parametrize("config", list(CONFIGS))
def test_robot_weighted_vmi_needs_the_weight_derivative(robot, config):
    """With W(q) re-evaluated, the paper's constant-W formula misses the dW/dq term."""
    kin, steps = stencil(robot, config, "force")
    w = joint_limit_weights(robot, kin.q)
    fd = fd4(lambda kk: vmi(kk.Jp, w=joint_limit_weights(robot, kk.q)).value, steps, robot.dof)
    frozen = vmi(kin.Jp, kin.dJp, w=w).gradient
    assert np.linalg.norm(frozen - fd) > 1e-2 * np.linalg.norm(fd)
    # ... and is the gradient with the weights held constant
    fd_frozen = fd4(lambda kk: vmi(kk.Jp, w=w).value, steps, robot.dof)
    assert_gradient(frozen, fd_frozen, RTOL)


def test_robot_indices_shapes_and_body_points(robot):
    kin, _ = stencil(robot, "overlap-a", "unloaded")
    res = body_vmi(kin.point_Jp, [RHO, NU], [1.0, 2.0], kin.point_dJp)
    assert res.gradient.shape == (robot.dof,)
    parts = [oriented_vmi(kin.point_Jp[j], r, kin.point_dJp[j]) for j, r in enumerate([RHO, NU])]
    assert res.value == pytest.approx(parts[0].value + 2.0 * parts[1].value, rel=1e-14)
    # the VMI of J_p equals that of the spatial linear-velocity rows shifted to the tip
    p = kin.shape.tip[:3, 3]
    skew = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
    Jp_from_J = kin.J[:3] - skew @ kin.J[3:]
    np.testing.assert_allclose(Jp_from_J, kin.Jp, rtol=1e-9, atol=1e-12)
