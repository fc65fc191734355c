"""Finite-difference baselines and references for J, C and their Hessians.

* :func:`paper_hessians` -- the paper's baseline (Section V-A): ``D = d E / d x_r`` and
  ``A = d B / d x_r`` from central perturbations of ``x_r`` (the joints and ``y_u(0)``), each
  perturbed problem one first-order IVP (eqs. ode_hess_1 .. ode_hess_3); then eqs.
  hessian_intermedia and grad_J_C. Note the sign: differentiating ``-E_u B_u^-1 B_q`` gives
  ``+E_u B_u^-1 A_u,r B_u^-1 B_q`` (the paper prints a minus), as
  ``d(B^-1) = -B^-1 dB B^-1``.
* :func:`bvp_jacobians` -- plain central differences of the solved tip pose (each
  perturbation a full BVP solve), twists from the matrix logarithm of
  ``g(q + h e_k) g(q - h e_k)^-1``.
* :func:`bvp_hessians` -- central differences of :func:`bvp_jacobians`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ctrqp.derivatives import first_order_twists
from ctrqp.mechanics import core
from ctrqp.mechanics.adaptive import evaluate_adaptive
from ctrqp.mechanics.shape import Shape


def first_order(robot, q, w, yu, *, integrator: str = "fixed", rtol: float = 1e-10):
    """``E`` (6 x NX twists), ``B`` (n+2 x NX) and the RHS count of one first-order IVP at
    ``x = [q, w, y_u(0)]`` (not necessarily a BVP solution), integrated by the core's
    fixed-step scheme (``"fixed"``) or SciPy (``"RK45"``, ``"RK23"``, ``"DOP853"``)."""
    nx = robot.dof + 6 + robot.n + 2
    S1 = np.eye(nx)
    if integrator == "fixed":
        Y, b, _, _, evals = core.evaluate(robot.tube_table, q, w, yu, S1, 0, np.zeros(0),
                                          robot.max_step)
    else:
        Y, b, evals = evaluate_adaptive(robot, q, w, yu, S1, method=integrator, rtol=rtol,
                                        atol=rtol * 1e-2)
    E, _ = first_order_twists(Y[:, 0], Y[:, 1:])
    return E, b[:, 1:], evals


def _jacobians(E, B, nq, Binv_Bqw):
    """``J = E_q - E_u B_u^-1 B_q`` and ``C`` (eq. Jacob_derive)."""
    JC = E[:, :nq + 6] - E[:, nq + 6:] @ Binv_Bqw
    return JC[:, :nq], JC[:, nq:]


def paper_hessians(shape: Shape, *, h: float = 1e-6, integrator: str = "fixed",
                   rtol: float = 1e-10):
    """The paper's finite-difference Hessians at a solved ``shape``.

    Returns ``(J, C, dJ, dC, rhs_evaluations)`` with ``dJ[:, :, k] = dJ/dq_k``.
    """
    robot = shape.robot
    nq, nu = robot.dof, robot.n + 2
    q, w, yu = shape.q, shape.wrench, shape.y_u0
    E, B, evals = first_order(robot, q, w, yu, integrator=integrator, rtol=rtol)
    Bu = B[:, nq + 6:]
    Binv_Bqw = np.linalg.solve(Bu, B[:, :nq + 6])
    J, C = _jacobians(E, B, nq, Binv_Bqw)
    # partial derivatives of J and C along x_r for r in q and y_u(0)
    dirs = list(range(nq)) + list(range(nq + 6, nq + 6 + nu))
    partial_J = np.zeros((6, nq, len(dirs)))
    partial_C = np.zeros((6, 6, len(dirs)))
    x0 = np.concatenate([q, w, yu])
    for j, r in enumerate(dirs):
        out = []
        for sign in (1.0, -1.0):
            x = x0.copy()
            x[r] += sign * h
            Er, Br, ev = first_order(robot, x[:nq], x[nq:nq + 6], x[nq + 6:],
                                     integrator=integrator, rtol=rtol)
            evals += ev
            out.append((Er, Br))
        D = (out[0][0] - out[1][0]) / (2 * h)
        A = (out[0][1] - out[1][1]) / (2 * h)
        # eq. hessian_intermedia (with the sign of the A_u term corrected)
        Eu, Du, Au = E[:, nq + 6:], D[:, nq + 6:], A[:, nq + 6:]
        dJC = (D[:, :nq + 6] - Du @ Binv_Bqw
               + Eu @ np.linalg.solve(Bu, Au @ Binv_Bqw)
               - Eu @ np.linalg.solve(Bu, A[:, :nq + 6]))
        partial_J[:, :, j], partial_C[:, :, j] = dJC[:, :nq], dJC[:, nq:]
    # eq. grad_J_C: d_q = partial_q - partial_u (B_u^-1 B_q)
    Binv_Bq = Binv_Bqw[:, :nq]
    dJ = partial_J[:, :, :nq] - partial_J[:, :, nq:] @ Binv_Bq
    dC = partial_C[:, :, :nq] - partial_C[:, :, nq:] @ Binv_Bq
    return J, C, dJ, dC, evals


def _twist(g_plus: np.ndarray, g_minus: np.ndarray, h: float) -> np.ndarray:
    """``log(g+ g-^-1)^vee / 2h`` as ``[v, omega]``."""
    X = scipy.linalg.logm(g_plus @ np.linalg.inv(g_minus)).real / (2.0 * h)
    return np.array([X[0, 3], X[1, 3], X[2, 3], X[2, 1], X[0, 2], X[1, 0]])


def bvp_jacobians(robot, q, wrench=None, *, h: float = 1e-6, h_wrench=(1e-5, 1e-7),
                  guess=None):
    """``(J, C, Jp)`` by central differences of full BVP solves of the tip pose.

    ``h`` perturbs the joints, ``h_wrench`` the force (N) and moment (N m) components.
    """
    base = robot.solve(q, wrench, guess=guess)
    q, w = base.q, base.wrench
    J = np.zeros((6, robot.dof))
    Jp = np.zeros((3, robot.dof))
    C = np.zeros((6, 6))
    for k in range(robot.dof):
        e = np.zeros(robot.dof)
        e[k] = h
        gp = robot.solve(q + e, w, guess=base).tip
        gm = robot.solve(q - e, w, guess=base).tip
        J[:, k] = _twist(gp, gm, h)
        Jp[:, k] = (gp[:3, 3] - gm[:3, 3]) / (2 * h)
    for k in range(6):
        e = np.zeros(6)
        e[k] = h_wrench[0] if k < 3 else h_wrench[1]
        gp = robot.solve(q, w + e, guess=base).tip
        gm = robot.solve(q, w - e, guess=base).tip
        C[:, k] = _twist(gp, gm, e[k])
    return J, C, Jp


def bvp_hessians(robot, q, wrench=None, *, h: float = 1e-4, h_inner: float = 1e-6,
                 guess=None):
    """``(dJ, dC, dJp)`` by central differences (step ``h``) of :func:`bvp_jacobians`."""
    base = robot.solve(q, wrench, guess=guess)
    q = base.q
    dJ = np.zeros((6, robot.dof, robot.dof))
    dC = np.zeros((6, 6, robot.dof))
    dJp = np.zeros((3, robot.dof, robot.dof))
    for k in range(robot.dof):
        e = np.zeros(robot.dof)
        e[k] = h
        Jp_, Cp_, Pp_ = bvp_jacobians(robot, q + e, base.wrench, h=h_inner, guess=base)
        Jm_, Cm_, Pm_ = bvp_jacobians(robot, q - e, base.wrench, h=h_inner, guess=base)
        dJ[:, :, k] = (Jp_ - Jm_) / (2 * h)
        dC[:, :, k] = (Cp_ - Cm_) / (2 * h)
        dJp[:, :, k] = (Pp_ - Pm_) / (2 * h)
    return dJ, dC, dJp
