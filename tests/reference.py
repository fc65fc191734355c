"""Independent reference solution of the CTR Cosserat-rod BVP for the tests.

Written from the paper (Section II-A, eqs. ode_kinematics, kinematics_relations, initial_cond,
boundary_definition), **not** from ``ctrqp.mechanics``: it shares only the tube parameters
(read from the robot's :class:`~ctrqp.robot.Tube` objects) and the package's conventions:
SI units, joints ``q = [alpha_1, beta_1, ..., alpha_n, beta_n]`` (innermost tube first) with
``beta_i <= 0`` the base of tube i behind the constraint plane at ``s = 0``, and the tip wrench
``[F, L]`` in the world frame.

* State ``y = [p (3), R (9, row-major), theta_2..theta_n, u_1z..u_nz, m_x^b, m_y^b]``.
* The arc length ``[0, s_e,1]`` is cut at the tube ends ``s_e,i = beta_i + l_i`` and the
  curvature transitions ``s_t,i = beta_i + l_s,i`` (only those > 0: a curved section starting
  behind the base plane is clipped at ``s = 0``); each piece is integrated with SciPy's
  ``solve_ivp`` (DOP853, rtol 1e-10, atol 1e-12). Tube i is present on ``[0, s_e,i]`` and
  curved on ``[max(0, s_t,i), s_e,i]``; after ``s_e,i`` its ``theta_i`` and ``u_iz`` are frozen,
  so the final state still holds ``u_iz(s_e,i)``.
* Shooting on ``y_u(0) = [u_1z(0), ..., u_nz(0), m_x^b(0), m_y^b(0)]`` with
  ``scipy.optimize.root`` (``hybr``), started from a caller-supplied guess so that the
  reference follows the same equilibrium branch as the code under test.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import scipy.integrate
import scipy.optimize

RTOL = 1e-10
ATOL = 1e-12


class ReferenceError(RuntimeError):
    """The reference integration or shooting failed (never returns a wrong number)."""


def _tube_table(robot):
    """Per tube: ``(E I, G J, kappa, l_s, l)`` computed from the tube's own dimensions."""
    rows = []
    for t in robot.tubes:
        inertia = math.pi * (t.outer_diameter**4 - t.inner_diameter**4) / 64.0
        rows.append((t.youngs_modulus * inertia, t.shear_modulus * 2.0 * inertia,
                     float(t.curvature), float(t.straight_length),
                     float(t.straight_length + t.curved_length)))
    return np.array(rows, dtype=float)


def _rz(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def segments(robot, q):
    """``[(s_a, s_b, present, curved), ...]`` covering ``[0, s_e,1]``."""
    tab = _tube_table(robot)
    q = np.asarray(q, dtype=float)
    beta = q[1::2]
    ends = beta + tab[:, 4]
    trans = beta + tab[:, 3]
    cuts = {0.0, *ends.tolist()}
    cuts.update(t for t in trans.tolist() if t > 0.0)
    cuts = sorted(c for c in cuts if 0.0 <= c <= ends[0])
    out = []
    for a, b in itertools.pairwise(cuts):
        if b - a <= 1e-15:
            continue
        mid = 0.5 * (a + b)
        present = ends > mid
        curved = present & (trans < mid)
        out.append((a, b, present, curved))
    return out


def _rhs_factory(tab, force, present, curved):
    n = tab.shape[0]
    ei, gj, kappa = tab[:, 0], tab[:, 1], tab[:, 2]
    sum_ei = float(np.sum(ei[present]))
    ek = np.where(curved, ei * kappa, 0.0)  # E I kappa where the tube is curved here
    coupling = np.where(curved, -kappa * ei / gj, 0.0)  # u_iz' = coupling_i * u_iy
    gj_present = np.where(present, gj, 0.0)
    ith = 12
    iuz = 12 + n - 1
    im = iuz + n
    fx, fy, fz = force

    def rhs(_s, y):
        R = y[3:12].reshape(3, 3)
        theta = np.empty(n)
        theta[0] = 0.0
        theta[1:] = y[ith:iuz]
        uz = y[iuz:im]
        mx, my = y[im], y[im + 1]
        c, s = np.cos(theta), np.sin(theta)
        # eq. kinematics_relations
        u1x = (mx + np.dot(c, ek)) / sum_ei
        u1y = (my + np.dot(s, ek)) / sum_ei
        uiy = -s * u1x + c * u1y
        mz = float(np.dot(gj_present, uz))
        u1z = uz[0]
        # R^T F
        rtf_x = R[0, 0] * fx + R[1, 0] * fy + R[2, 0] * fz
        rtf_y = R[0, 1] * fx + R[1, 1] * fy + R[2, 1] * fz
        dy = np.empty_like(y)
        dy[0:3] = R[:, 2]  # p' = R e3
        # R' = R u^
        uhat = np.array([[0.0, -u1z, u1y], [u1z, 0.0, -u1x], [-u1y, u1x, 0.0]])
        dy[3:12] = (R @ uhat).ravel()
        dy[ith:iuz] = np.where(present[1:], uz[1:] - u1z, 0.0)  # theta_i'
        dy[iuz:im] = np.where(present, coupling * uiy, 0.0)  # u_iz'
        # m_xy' = (-u^ m - e3^ R^T F)_xy
        dy[im] = -(u1y * mz - u1z * my) + rtf_y
        dy[im + 1] = -(u1z * mx - u1x * mz) - rtf_x
        return dy

    return rhs


def integrate(robot, q, wrench, y_u0, *, dense=False):
    """Integrate the IVP from ``s = 0`` to ``s_e,1``; returns ``(y_tip, pieces)``.

    ``pieces`` is a list of ``solve_ivp`` results (with dense output when ``dense``).
    """
    tab = _tube_table(robot)
    n = tab.shape[0]
    q = np.asarray(q, dtype=float)
    w = np.zeros(6) if wrench is None else np.asarray(wrench, dtype=float)
    yu = np.asarray(y_u0, dtype=float)
    alpha, beta = q[0::2], q[1::2]
    uz0 = yu[:n]
    # eq. initial_cond
    y = np.zeros(12 + (n - 1) + n + 2)
    y[3:12] = _rz(alpha[0] - beta[0] * uz0[0]).ravel()
    y[12:12 + n - 1] = (alpha[1:] - alpha[0]) - (beta[1:] * uz0[1:] - beta[0] * uz0[0])
    y[12 + n - 1:12 + 2 * n - 1] = uz0
    y[-2:] = yu[n:]
    pieces = []
    for a, b, present, curved in segments(robot, q):
        rhs = _rhs_factory(tab, w[:3], present, curved)
        sol = scipy.integrate.solve_ivp(rhs, (a, b), y, method="DOP853", rtol=RTOL, atol=ATOL,
                                        dense_output=dense)
        if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])):
            raise ReferenceError(f"solve_ivp failed on [{a}, {b}]: {sol.message}")
        pieces.append(sol)
        y = sol.y[:, -1].copy()
    return y, pieces


def boundary(robot, q, wrench, y_u0):
    """Scaled boundary residual of eq. boundary_definition (1/m) and the tip state."""
    tab = _tube_table(robot)
    n = tab.shape[0]
    w = np.zeros(6) if wrench is None else np.asarray(wrench, dtype=float)
    y, _ = integrate(robot, q, w, y_u0)
    R = y[3:12].reshape(3, 3)
    rtl = R.T @ w[3:]
    uz = y[12 + n - 1:12 + 2 * n - 1]
    m_xy = y[-2:]
    b = np.empty(n + 2)
    b[0] = uz[0] - rtl[2] / tab[0, 1]  # (G J_1 u_1z - e3^T R^T L) / (G J_1)
    b[1:n] = uz[1:]  # u_iz(s_e,i) = 0
    b[n:] = (m_xy - rtl[:2]) / tab[0, 0]  # (m_xy - (R^T L)_xy) / (E I_1)
    return b, y


def solve(robot, q, wrench, y_u0_guess, *, tol=1e-9):
    """Shooting: ``y_u(0)`` with the scaled boundary residual below ``tol``, and the tip state."""
    guess = np.asarray(y_u0_guess, dtype=float)

    def fun(x):
        return boundary(robot, q, wrench, x)[0]

    def jac(x):  # central differences, steps well above the integrator's noise
        f = len(x)
        out = np.empty((f, f))
        for k in range(f):
            h = 1e-6 * max(1.0, abs(x[k]))
            xp, xm = x.copy(), x.copy()
            xp[k] += h
            xm[k] -= h
            out[:, k] = (fun(xp) - fun(xm)) / (2.0 * h)
        return out

    sol = scipy.optimize.root(fun, guess, jac=jac, method="hybr",
                              options={"xtol": 1e-14, "maxfev": 400})
    b, y = boundary(robot, q, wrench, sol.x)
    res = float(np.max(np.abs(b)))
    if not res <= tol:
        raise ReferenceError(f"reference shooting did not converge: residual {res:.3g} "
                             f"({sol.message})")
    return sol.x, y, res


def reference_tip(robot, q, wrench, y_u0_guess):
    """Tip pose (4 x 4) and ``y_u(0)`` of the reference solution near ``y_u0_guess``."""
    yu, y, _ = solve(robot, q, wrench, y_u0_guess)
    g = np.eye(4)
    g[:3, :3] = y[3:12].reshape(3, 3)
    g[:3, 3] = y[0:3]
    return g, yu
