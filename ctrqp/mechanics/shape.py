"""The solved shape of a robot: backbone samples, tip pose and the shooting solution."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from ctrqp.description import RobotDescription
    from ctrqp.mechanics.stability import Stability


@dataclass(frozen=True)
class Shape:
    """Equilibrium shape of a robot at joints ``q`` under the tip ``wrench`` (world frame).

    Attributes
    ----------
    s:
        Arc-length samples (m), from the base plane ``s = 0`` to the tip ``s_e,1``.
    positions, rotations:
        Backbone points ``p(s)`` (N x 3, m) and frames ``R(s)`` of tube 1 (N x 3 x 3).
    theta:
        Relative twist angles ``theta_i(s)`` of tubes 2..n (N x (n-1), rad).
    torsion:
        Torsion rates ``u_iz(s)`` (N x n, 1/m); frozen after tube i ends.
    moment:
        Total internal moment ``m^b(s)`` in the first material frame (N x 3, N m).
    y_u0:
        The solved unknown initial values ``[u_1z(0), ..., u_nz(0), m_x^b(0), m_y^b(0)]``.
    residual:
        Max-norm of the scaled boundary residual (1/m) at the solution.
    iterations, rhs_evaluations:
        Newton iterations and right-hand-side evaluations spent by the solve.
    chord_matrix:
        The boundary Jacobian ``B_u = d b / d y_u(0)`` of the solve: exact at this solution
        after a Newton solve, inherited from the guess after a chord solve
        (:attr:`bc_jacobian` is always exact). Warm starts from this shape iterate with it,
        unless the kinematics' first pass kept the exact one (:attr:`warm_matrix`).
    method:
        How the solve converged: ``"chord"``, ``"newton"``, ``"continuation"``,
        ``"restarts"``, ``"scipy-root"``, ``"snap-through"``, ``"multistart"`` or
        ``"cold-fallback"`` (a warm start that lost its branch; see
        :mod:`ctrqp.mechanics.shooting`).

    The elastic stability (:attr:`stability`, :attr:`stable`, :attr:`jacobi_test`) is computed
    on first use and cached.
    """

    robot: RobotDescription
    q: np.ndarray
    wrench: np.ndarray
    s: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    theta: np.ndarray
    torsion: np.ndarray
    moment: np.ndarray
    y_u0: np.ndarray
    residual: float
    iterations: int
    rhs_evaluations: int
    chord_matrix: np.ndarray
    method: str
    _bc: list = field(default_factory=list, repr=False, compare=False)
    _jacobi: list = field(default_factory=list, repr=False, compare=False)
    _fields: list = field(default_factory=list, repr=False, compare=False)
    _first: list = field(default_factory=list, repr=False, compare=False)
    _tangent: list = field(default_factory=list, repr=False, compare=False)

    @property
    def bc_jacobian(self) -> np.ndarray:
        """``B_u = d b / d y_u(0)`` at the solution (scaled residual, eq. IVP_db)."""
        if not self._bc:
            if self.method == "chord":
                from ctrqp.mechanics import core

                self._bc.append(core.boundary_residual(
                    self.robot.tube_table, self.q, self.wrench, self.y_u0,
                    core.unknown_seeds(self.robot.n), np.zeros(0), self.robot.max_step,
                    False)[1])
            else:
                self._bc.append(self.chord_matrix)
        return self._bc[0]

    @property
    def bc_condition(self) -> float:
        """2-norm condition number of ``B_u``: large values mean the solution is close to a
        bifurcation (elastic instability / snapping), where equilibria merge."""
        return float(np.linalg.cond(self.bc_jacobian))

    @property
    def jacobi_test(self) -> Stability:
        """The conjugate-point test of this equilibrium
        (:func:`ctrqp.mechanics.stability.elastic_stability`): measure, index, determinant."""
        if not self._jacobi:
            from ctrqp.mechanics.stability import elastic_stability

            self._jacobi.append(elastic_stability(self, fields=tuple(self._fields)))
            self._fields.clear()
        return self._jacobi[0]

    @property
    def untested(self) -> bool:
        """Whether the Jacobi test is neither computed nor has its fields kept."""
        return not (self._jacobi or self._fields)

    def with_fields(self, s: np.ndarray, nodes: np.ndarray, column: int,
                    Bu: np.ndarray) -> Shape:
        """This shape with the Jacobi fields of an integration at its solution kept for
        :attr:`jacobi_test` (which then needs no integration of its own): the jets ``nodes``
        at the grid nodes ``s``, the fields in the columns ``column .. column + n + 1``, and
        that integration's ``B_u``; returns ``self``."""
        if not self._jacobi:
            self._fields[:] = [s, nodes, column, Bu]
        return self

    def with_first_pass(self, Y: np.ndarray, b: np.ndarray, evals: int) -> Shape:
        """This shape with the jets of an integration at its solution seeded along every input
        ``x = [q, w, y_u(0)]`` (the first pass of :func:`ctrqp.derivatives.kinematics_at`
        without body points: tip state ``Y``, boundary ``b``, ``evals`` evaluations), which the
        kinematics then reuse; returns ``self``."""
        self._first[:] = [Y, b, evals]
        return self

    @property
    def first_pass(self) -> tuple[np.ndarray, np.ndarray, int] | None:
        """The jets kept by :meth:`with_first_pass`, else ``None``."""
        return (self._first[0], self._first[1], self._first[2]) if self._first else None

    def with_boundary_derivatives(self, Bu: np.ndarray, Bx: np.ndarray) -> Shape:
        """This shape with the boundary residual's derivatives at its solution, ``B_u = d b /
        d y_u(0)`` and ``B_x = d b / d [q, w]`` (the columns of an integration seeded along
        every input: the kinematics' first pass), kept for the warm starts from it
        (:attr:`warm_matrix`, :meth:`predicted_y_u0`); returns ``self``."""
        self._tangent[:] = [Bu, Bx]
        return self

    @property
    def keeps_tangent(self) -> bool:
        """Whether :meth:`with_boundary_derivatives` kept ``B_u`` and ``B_x`` (the kinematics
        were computed at this shape), so that :meth:`predicted_y_u0` follows the branch's
        tangent."""
        return bool(self._tangent)

    @property
    def warm_matrix(self) -> np.ndarray:
        """The ``B_u`` warm starts from this shape begin their chord iterations with: the exact
        one where :meth:`with_boundary_derivatives` kept it, else :attr:`chord_matrix`."""
        return self._tangent[0] if self._tangent else self.chord_matrix

    def predicted_y_u0(self, q: np.ndarray, wrench: np.ndarray) -> np.ndarray:
        """``y_u(0)`` at the neighbouring inputs ``(q, wrench)`` to first order along this
        equilibrium's branch (the tangent predictor of continuation methods): ``y_u(0) -
        B_u^-1 B_x [dq, dw]`` where :meth:`with_boundary_derivatives` kept the derivatives,
        else (or where ``B_u`` is singular) this shape's ``y_u(0)``."""
        if not self._tangent:
            return self.y_u0.copy()
        Bu, Bx = self._tangent
        dx = np.concatenate((np.asarray(q, dtype=np.float64) - self.q,
                             np.asarray(wrench, dtype=np.float64) - self.wrench))
        try:
            step = np.linalg.solve(Bu, Bx @ dx)
        except np.linalg.LinAlgError:
            return self.y_u0.copy()
        return self.y_u0 - step if np.isfinite(step).all() else self.y_u0.copy()

    def with_test(self, test: Stability) -> Shape:
        """This shape with its Jacobi test ``test`` (computed elsewhere, as
        :attr:`jacobi_test` would) cached; returns ``self``."""
        if not self._jacobi:
            self._jacobi.append(test)
        return self

    @property
    def stability(self) -> float:
        """Elastic stability measure: ``det(B_u) (sum E I)^2`` on a stable equilibrium (1 for
        straight torsion-free tubes), ``-|det(B_u)| (sum E I)^2`` on an unstable one; it is
        zero exactly where equilibria bifurcate (see :mod:`ctrqp.mechanics.stability`)."""
        return float(self.jacobi_test.value)

    @property
    def stable(self) -> bool:
        """Whether the equilibrium is elastically stable: no conjugate point along the arc
        length (a positive definite second variation of the energy)."""
        return self.jacobi_test.stable

    @property
    def tip(self) -> np.ndarray:
        """Tip pose ``g(s_e,1)`` as a 4 x 4 homogeneous matrix."""
        g = np.eye(4)
        g[:3, :3] = self.rotations[-1]
        g[:3, 3] = self.positions[-1]
        return g

    @property
    def tip_position(self) -> np.ndarray:
        """Tip position ``p(s_e,1)`` (m)."""
        return self.positions[-1].copy()

    @property
    def length(self) -> float:
        """Arc length of the backbone, ``s_e,1 = beta_1 + l_1`` (m)."""
        return float(self.q[1] + self.robot.tubes[0].length)

    @classmethod
    def from_path(cls, robot: RobotDescription, q: np.ndarray, wrench: np.ndarray, path: np.ndarray,
                  **solution) -> Shape:
        """Build a shape from the core's ``path`` rows ``[s, R (9), p (3), theta, u_z, m_xy]``."""
        s, rotations, positions, theta, torsion, moment = _split_path(
            np.ascontiguousarray(path), robot.tube_table, np.asarray(q, dtype=np.float64))
        return cls(robot=robot, q=q, wrench=wrench, s=s, positions=positions,
                   rotations=rotations, theta=theta, torsion=torsion, moment=moment, **solution)


@njit(cache=True)
def _split_path(path: np.ndarray, table: np.ndarray, q: np.ndarray):
    """The backbone arrays of :meth:`Shape.from_path` (``s``, ``R``, ``p``, ``theta``,
    ``u_z``, ``m^b``), ``m_z = G sum_i J_i u_iz`` over the tubes present at each sample (a
    tube's end counts within 1e-15 m)."""
    N, n = path.shape[0], table.shape[0]
    s = path[:, 0].copy()
    rotations = path[:, 1:10].copy().reshape(N, 3, 3)
    positions = path[:, 10:13].copy()
    theta = path[:, 13:12 + n].copy()
    torsion = path[:, 12 + n:12 + 2 * n].copy()
    ends = np.empty(n)
    for i in range(n):
        ends[i] = q[2 * i + 1] + table[i, 4] + 1e-15
    moment = np.empty((N, 3))
    for k in range(N):
        moment[k, 0] = path[k, 12 + 2 * n]
        moment[k, 1] = path[k, 13 + 2 * n]
        m_z = 0.0
        for i in range(n):
            present = 1.0 if s[k] <= ends[i] else 0.0
            m_z += present * table[i, 1] * torsion[k, i]
        moment[k, 2] = m_z
    return s, rotations, positions, theta, torsion, moment
