"""Derivative propagation: Jacobian, compliance and their q-derivatives (paper Section III).

Two integrations of the jet core after the shape is solved:

1. first order along every input ``x = [q, w, y_u(0)]`` (eqs. IVP_dg, IVP_db, EV): gives
   ``E`` and ``B`` at the tip, the elimination ``d y_u(0) / d(q, w) = -B_u^-1 [B_q B_w]``
   (eq. IVP_boundary_constr; ``B_u`` is square and invertible at a regular solution, so the
   pseudo-inverse of eq. Jacob_derive is the inverse) and ``J``, ``C`` (eq. Jacob_derive);
2. with ``hessians``, second order along the *total* directions ``d_k = [e_k, dy_u/dx_k]``
   for the pairs (q_a, q_b) and (q_a, w_m) (eq. DU restricted to the pairs the Hessians
   need). Eliminating ``d^2 y_u / dx_a dx_b = -B_u^-1 b_xx[d_a, d_b]`` gives the total
   second derivatives of the state, equivalent to eqs. grad_J_C and hessian_intermedia but
   with 57 instead of 153 second-order directions for three tubes. With
   ``hessians=JACOBIAN_ONLY`` the pass runs along the q directions alone, the pairs (q_a,
   q_b) (21 for three tubes), and gives ``dJ`` without ``dC`` (what the manipulability
   gradients and the drift bound of a control step need, unless a task uses the compliance).

Twists follow the paper: ``J = [((d_q1 g) g^-1)^vee ...]`` with ``xi = [v, omega]``; the tip
position Jacobian ``Jp = dp/dq`` is reported separately (``p-dot = v + omega x p``).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
from numba import njit

from ctrqp.errors import ConfigurationError
from ctrqp.mechanics import core
from ctrqp.mechanics.shape import Shape
from ctrqp.mechanics.shooting import solve_shape
from ctrqp.mechanics.state import first_order_twists, omega

JACOBIAN_ONLY: Final = "J"
"""``hessians=JACOBIAN_ONLY``: the q-derivatives of ``J`` (and ``Jp``) without those of ``C``
(``dC``, ``dCp`` are ``None``); about 40 % of the second-order pass is saved."""

Hessians = bool | Literal["J"]
"""What ``hessians`` asks for: ``False`` none, ``True`` ``dJ`` and ``dC``, ``"J"``
(:data:`JACOBIAN_ONLY`) ``dJ`` alone."""


@dataclass(frozen=True)
class Kinematics:
    """Differential kinematics at a solved shape.

    Tip quantities: ``J`` (6 x 2n spatial Jacobian), ``C`` (6 x 6 compliance, columns for
    ``[F, L]``), ``Jp`` (3 x 2n, ``dp/dq``), ``Cp`` (3 x 6, ``dp/dw``). With ``hessians``:
    ``dJ`` (6 x 2n x 2n, ``dJ[:, :, k] = dJ/dq_k``), ``dC`` (6 x 6 x 2n), ``dJp`` (3 x 2n x 2n),
    ``dCp`` (3 x 6 x 2n); otherwise ``None`` (``dC``, ``dCp`` also with
    ``hessians=JACOBIAN_ONLY``).

    Body points at arc lengths ``points`` (m,): ``point_positions`` (m x 3),
    ``point_rotations`` (m x 3 x 3), ``point_J`` (m x 6 x 2n), ``point_Jp`` (m x 3 x 2n) and
    with hessians ``point_dJ`` (m x 6 x 2n x 2n), ``point_dJp`` (m x 3 x 2n x 2n).

    With the stability (:func:`with_stability`): ``stability`` (the measure of
    :attr:`Shape.stability`), ``stability_index`` (negative eigenvalues of the second
    variation) and ``stability_gradient`` (2n,, its q-gradient by propagation); otherwise
    ``None``.

    ``dyu_dx`` ((n + 2) x (2n + 6)): ``d y_u(0) / d(q, w)`` of the elimination (eq.
    IVP_boundary_constr), the tangent of the equilibrium branch (``None`` for kinematics made
    without it); :meth:`Configuration.predicted <ctrqp.configuration.Configuration.predicted>`
    predicts a warm start from it.
    """

    shape: Shape
    J: np.ndarray
    C: np.ndarray
    Jp: np.ndarray
    Cp: np.ndarray
    dJ: np.ndarray | None
    dC: np.ndarray | None
    dJp: np.ndarray | None
    dCp: np.ndarray | None
    points: np.ndarray
    point_positions: np.ndarray
    point_rotations: np.ndarray
    point_J: np.ndarray
    point_Jp: np.ndarray
    point_dJ: np.ndarray | None
    point_dJp: np.ndarray | None
    rhs_evaluations: int
    stability: float | None = None
    stability_index: int | None = None
    stability_gradient: np.ndarray | None = None
    dyu_dx: np.ndarray | None = None

    @property
    def q(self) -> np.ndarray:
        """Joint vector of the shape."""
        return self.shape.q

    @property
    def robot(self):
        """The robot."""
        return self.shape.robot

    @property
    def hessians(self) -> bool:
        """Whether the q-derivatives of ``J`` were computed."""
        return self.dJ is not None

    def covers(self, hessians: Hessians) -> bool:
        """Whether these kinematics hold the derivatives that ``hessians`` asks for."""
        if isinstance(hessians, str):  # JACOBIAN_ONLY
            return self.dJ is not None
        return self.dC is not None or not hessians


def check_points(shape: Shape, points: Sequence[float] | None) -> np.ndarray:
    """Arc lengths of body points as an array within ``[0, s_e,1]``."""
    if points is None:
        return np.zeros(0)
    arr = np.atleast_1d(np.asarray(points, dtype=np.float64))
    if arr.ndim != 1:
        raise ConfigurationError(f"points must be a 1-D list of arc lengths, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ConfigurationError(f"points must be finite, got {arr}")
    tip = shape.length
    if (arr < 0.0).any() or (arr > tip * (1 + 1e-12)).any():
        raise ConfigurationError(
            f"body points must lie on the backbone [0, {tip:.6g}] m, got {arr}")
    return np.minimum(arr, tip)


@functools.lru_cache(maxsize=8)
def pair_index(nq: int, m: int) -> np.ndarray:
    """Column of the second-order pair (a, b) = (b, a), a < nq, a <= b < m, in the jets'
    row-major triangle order (see :mod:`ctrqp.mechanics.jets`); -1 where not computed.
    Cached (read-only): it depends on the tube count only."""
    index = -np.ones((m, m), dtype=np.int64)
    count = 0
    for a in range(nq):
        for b in range(a, m):
            index[a, b] = index[b, a] = count
            count += 1
    index.flags.writeable = False
    return index


@njit(cache=True)
def second_order_twists(Y0, Y1, Y2, index, nq):
    """q-derivatives of the twist columns: ``dT[:, k, a] = d xi_k / d q_a`` (6 x m x nq) and of
    the position columns (3 x m x nq), from the state ``Y0`` (NS,), its total first derivatives
    ``Y1`` (NS x m) and total second derivatives ``Y2`` (NS x P) indexed by ``index``:
    ``d omega_k = (R_ka R^T + R_k R_a^T)^vee``, ``d v_k = p_ka - d omega_k x p - omega_k x p_a``.
    """
    m = Y1.shape[1]
    Y0c = np.empty((Y0.shape[0], 1))
    Y0c[:, 0] = Y0
    p = Y0[9:12]
    dT = np.empty((6, m, nq))
    dP = np.empty((3, m, nq))
    omegas = np.empty((m, 3))
    for k in range(m):
        omegas[k, 0], omegas[k, 1], omegas[k, 2] = omega(Y1, k, Y0c, 0)
    for k in range(m):
        om = (omegas[k, 0], omegas[k, 1], omegas[k, 2])
        for a in range(nq):
            c = index[k, a]
            w2 = omega(Y2, c, Y0c, 0)
            w11 = omega(Y1, k, Y1, a)
            d_om = (w2[0] + w11[0], w2[1] + w11[1], w2[2] + w11[2])
            pka = Y2[9:12, c]
            pa = Y1[9:12, a]
            dv0 = pka[0] - (d_om[1] * p[2] - d_om[2] * p[1]) - (om[1] * pa[2] - om[2] * pa[1])
            dv1 = pka[1] - (d_om[2] * p[0] - d_om[0] * p[2]) - (om[2] * pa[0] - om[0] * pa[2])
            dv2 = pka[2] - (d_om[0] * p[1] - d_om[1] * p[0]) - (om[0] * pa[1] - om[1] * pa[0])
            dT[0, k, a] = dv0
            dT[1, k, a] = dv1
            dT[2, k, a] = dv2
            for i in range(3):
                dT[3 + i, k, a] = d_om[i]
                dP[i, k, a] = pka[i]
    return dT, dP


@njit(cache=True)
def first_pass(Y, b, Yp, m):
    """Eliminate the shooting unknowns after pass 1 (eqs. IVP_boundary_constr, Jacob_derive):
    ``Z = d y_u(0) / d(q, w) = -B_u^-1 [B_q B_w]`` from the boundary jets ``b``, then the twist
    and position columns of the tip state ``Y`` and of the body-point states ``Yp`` (row 0 the
    tip). Returns ``(Z, states, twists (P+1 x 6 x m), positions (P+1 x 3 x m))``."""
    Z = -np.linalg.solve(np.ascontiguousarray(b[:, 1 + m:]), np.ascontiguousarray(b[:, 1:1 + m]))
    count = Yp.shape[0] + 1
    states = np.empty((count, Y.shape[0], Y.shape[1]))
    states[0] = Y
    states[1:] = Yp
    twists = np.empty((count, 6, m))
    positions = np.empty((count, 3, m))
    for j in range(count):
        Yj = states[j]
        total = Yj[:, 1:1 + m] + np.ascontiguousarray(Yj[:, 1 + m:]) @ Z
        twists[j], positions[j] = first_order_twists(Yj[:, 0].copy(), total)
    return Z, states, twists, positions


@njit(cache=True)
def tip_columns(X, nq):
    """The tip's columns of ``X`` (row 0 of the states, then the inputs, as :func:`first_pass`
    and :func:`second_pass` return them) split into the joints' and the wrench's: ``J, C``
    from the twists, ``dJ, dC`` from their q-derivatives (views)."""
    return X[0, :, :nq], X[0, :, nq:]


@njit(cache=True)
def second_seeds(Z, m, m2):
    """Seeds of pass 2: the total directions ``d_k = [e_k; Z_k]``, ``k < m2``, as the columns
    of an ``(m + n + 2) x m2`` array (``Z = d y_u(0) / d(q, w)`` of :func:`first_pass`)."""
    S1 = np.zeros((m + Z.shape[0], m2))
    for k in range(m2):
        S1[k, k] = 1.0
        for r in range(Z.shape[0]):
            S1[m + r, k] = Z[r, k]
    return S1


@njit(cache=True)
def second_pass(Y2, b2, Yp2, states, Bu, index, nq, m):
    """After pass 2 (second order along the ``m`` total directions): ``d^2 y_u(0) / dx_a dx_b
    = -B_u^-1 b_xx``, the total second derivatives of every state and their twist / position
    q-derivatives (:func:`second_order_twists`), row 0 the tip; ``states`` the pass-1 jets,
    whose last ``n + 2`` columns are along ``y_u(0)``."""
    Zab = -np.linalg.solve(Bu, np.ascontiguousarray(b2[:, 1 + m:]))
    count = Yp2.shape[0] + 1
    nu = Bu.shape[0]
    dT = np.empty((count, 6, m, nq))
    dP = np.empty((count, 3, m, nq))
    for j in range(count):
        Y2j = Y2 if j == 0 else Yp2[j - 1]
        u = states[j].shape[1] - nu
        total = Y2j[:, 1 + m:] + np.ascontiguousarray(states[j][:, u:]) @ Zab
        dT[j], dP[j] = second_order_twists(Y2j[:, 0].copy(), np.ascontiguousarray(
            Y2j[:, 1:1 + m]), total, index, nq)
    return dT, dP


def kinematics(robot, q, wrench=None, *, hessians: Hessians = False,
               points: Sequence[float] | None = None, guess=None) -> Kinematics:
    """Solve the shape and propagate derivatives; see :class:`Kinematics` and the module notes.

    ``guess`` warm-starts the shape solve (a previous :class:`Shape` or ``y_u0``).
    """
    _check_hessians(hessians)  # before the solve
    shape = solve_shape(robot, q, wrench, guess=guess)
    return kinematics_at(shape, hessians=hessians, points=points)


def _check_hessians(hessians) -> None:
    if hessians not in (False, True, JACOBIAN_ONLY):
        raise ConfigurationError(f"hessians must be False, True or {JACOBIAN_ONLY!r}, got "
                                 f"{hessians!r}")


def kinematics_at(shape: Shape, *, hessians: Hessians = False,
                  points: Sequence[float] | None = None) -> Kinematics:
    """Derivative propagation at an already solved ``shape``. Where the shape's Jacobi test
    is not computed yet, the first-order pass keeps its Jacobi fields for it
    (:meth:`Shape.with_fields`); where the solve kept its own first pass
    (:meth:`Shape.with_first_pass`, a batch's cold rows) and no body points are asked for, it
    is reused."""
    robot = shape.robot
    tp, max_step = robot.tube_table, robot.max_step
    fields = 1 + robot.dof + 6  # the first column along y_u(0) in pass 1

    def integrate(S1, R, pts):
        kept = shape.first_pass
        reuse = kept is not None and R == 0 and pts.size == 0  # the solve's own first pass
        record = not reuse and R == 0 and shape.untested  # the fields of the Jacobi test
        if reuse:
            Y, b, Yp, evals = kept[0], kept[1], np.zeros((0, *kept[0].shape)), kept[2]
        else:
            Y, b, Yp, path, evals, nodes = core.evaluate_nodes(
                tp, shape.q, shape.wrench, shape.y_u0, S1, R, pts, max_step, record)
        if R == 0:  # for the next warm start: the exact B_u and the tangent predictor
            Bu = np.ascontiguousarray(b[:, fields:])
            shape.with_boundary_derivatives(Bu, np.ascontiguousarray(b[:, 1:fields]))
            if record:
                shape.with_fields(np.ascontiguousarray(path[:, 0]), nodes, fields, Bu)
        return Y, b, Yp, evals

    return propagate(shape, integrate, hessians=hessians, points=points)


def propagate(shape: Shape, integrate, *, hessians: Hessians = False,
              points: Sequence[float] | None = None) -> Kinematics:
    """The two passes of the module notes with the integrator ``integrate(S1, R, points) ->
    (Y_tip, b, Y_points, rhs_evaluations)`` (seeds and second-order rows as in
    :func:`ctrqp.mechanics.core.evaluate`, ascending points): :func:`kinematics_at` uses the
    fixed-step core, a reference may use SciPy's adaptive integrators."""
    _check_hessians(hessians)
    robot = shape.robot
    nq = robot.dof
    nx = nq + 6 + robot.n + 2
    m = nq + 6
    pts = check_points(shape, points)
    order = np.argsort(pts, kind="stable")
    back = np.argsort(order)

    # pass 1: first order along every input (E, V and B)
    Y, b, Yp, evals = integrate(np.eye(nx), 0, pts[order])
    Yp = np.ascontiguousarray(Yp[back])
    Z, states, first, first_p = first_pass(Y, b, Yp, m)
    (J, C), (Jp, Cp) = tip_columns(first, nq), tip_columns(first_p, nq)
    point_J, point_Jp = first[1:, :, :nq], first_p[1:, :, :nq]
    point_R = Yp[:, 0:9, 0].reshape(-1, 3, 3)
    point_p = Yp[:, 9:12, 0].copy()

    dJ = dC = dJp = dCp = point_dJ = point_dJp = None
    if hessians:
        # pass 2: second order along the total directions d_k = [e_k; Z_k] (q only for "J")
        m2 = nq if hessians == JACOBIAN_ONLY else m
        Y2, b2, Yp2, evals2 = integrate(second_seeds(Z, m, m2), nq, pts[order])
        evals += evals2
        second, second_p = second_pass(Y2, b2, np.ascontiguousarray(Yp2[back]), states,
                                       np.ascontiguousarray(b[:, 1 + m:]), pair_index(nq, m2),
                                       nq, m2)
        (dJ, dC), (dJp, dCp) = tip_columns(second, nq), tip_columns(second_p, nq)
        if m2 != m:
            dC = dCp = None
        point_dJ, point_dJp = second[1:, :, :nq], second_p[1:, :, :nq]

    return Kinematics(shape=shape, J=J, C=C, Jp=Jp, Cp=Cp, dJ=dJ, dC=dC, dJp=dJp, dCp=dCp,
                      points=pts, point_positions=point_p, point_rotations=point_R,
                      point_J=point_J, point_Jp=point_Jp, point_dJ=point_dJ,
                      point_dJp=point_dJp, rhs_evaluations=int(evals), dyu_dx=Z)


@njit(cache=True)
def tip_sets(tp, qs, ws, yus, tips, bounds, max_step, index, m2):
    """The tip's ``J``, ``C``, ``Jp``, ``Cp``, ``dJ`` and ``dC`` of many solved rows in one
    call, exactly as :func:`kinematics_at` computes them from a kept first pass (the same
    kernels with the same arguments: the same bits): ``tips[i]``, ``bounds[i]`` are row
    ``i``'s tip and boundary jets along every input (:meth:`Shape.first_pass
    <ctrqp.mechanics.shape.Shape.first_pass>`) at its unknowns ``yus[i]``; ``index`` is
    :func:`pair_index` ``(nq, m2)``; ``m2 = 2n + 6`` gives ``dJ`` and ``dC``, ``m2 = 2n``
    ``dJ`` alone (``dC`` left zero). Arrays with the rows first."""
    count, nq = qs.shape
    m = nq + 6
    empty = np.zeros((0, tips.shape[1], tips.shape[2]))
    no_points = np.zeros(0)
    J, C = np.zeros((count, 6, nq)), np.zeros((count, 6, 6))
    Jp, Cp = np.zeros((count, 3, nq)), np.zeros((count, 3, 6))
    dJ, dC = np.zeros((count, 6, nq, nq)), np.zeros((count, 6, 6, nq))
    for i in range(count):
        Z, states, first, first_p = first_pass(tips[i], bounds[i], empty, m)
        J[i], C[i] = tip_columns(first, nq)
        Jp[i], Cp[i] = tip_columns(first_p, nq)
        Y2, b2, Yp2, _, _, _ = core.evaluate_nodes(tp, qs[i], ws[i], yus[i],
                                                   second_seeds(Z, m, m2), nq, no_points,
                                                   max_step, False)
        second, _ = second_pass(Y2, b2, Yp2, states, np.ascontiguousarray(bounds[i][:, 1 + m:]),
                                index, nq, m2)
        dJ[i], dC_i = tip_columns(second, nq)
        if m2 == m:
            dC[i] = dC_i
    return J, C, Jp, Cp, dJ, dC


def with_stability(kin: Kinematics) -> Kinematics:
    """``kin`` with the elastic stability measure of its shape, its index and its q-gradient
    (:func:`ctrqp.mechanics.stability.stability_gradient`; the test is cached on the shape)."""
    from ctrqp.mechanics.stability import stability_gradient

    if kin.stability_gradient is not None:
        return kin
    test, grad = stability_gradient(kin.shape)
    return dataclasses.replace(kin, stability=float(test.value), stability_index=int(test.index),
                               stability_gradient=grad)
