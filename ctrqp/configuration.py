"""The state of a robot: joints, tip wrench, the solved shape and its kinematics, cached.

A :class:`Configuration` is what a control loop passes from step to step (the model is
pink's / mink's ``Configuration``)::

    cfg = Configuration(robot, q0, wrench)
    out = solver.solve(cfg, stack, dt)      # prepares exactly the kinematics the stack needs
    cfg = cfg.integrate(out.qdot, dt)       # the next state, on the same equilibrium branch

It owns the equilibrium branch: the shape is solved once, at construction, and every
configuration derived from it (:meth:`integrate`, :meth:`with_wrench`) is warm-started from it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ctrqp.derivatives import Hessians, Kinematics, kinematics_at, with_stability
from ctrqp.description import RobotDescription
from ctrqp.errors import ConfigurationError
from ctrqp.mechanics.shape import Shape
from ctrqp.mechanics.shooting import check_wrench, solve_shape

__all__ = ["POINT_TOLERANCE", "BodyPoint", "Configuration", "body_point"]

POINT_TOLERANCE = 1e-9
"""Two arc lengths closer than this (m) name the same body point."""

CACHE_SIZE = 2
"""Kinematics kept per configuration (the loop asks for at most two different sets)."""


class Configuration:
    """Joints ``q``, tip ``wrench`` (world frame ``[F, L]``) and the equilibrium ``shape``.

    ``guess`` (a previous :class:`~ctrqp.mechanics.shape.Shape`) selects the equilibrium branch;
    without it the solve is cold (see :mod:`ctrqp.mechanics.shooting`). Raises
    :class:`~ctrqp.errors.ConfigurationError` for an invalid ``q`` or wrench and
    :class:`~ctrqp.errors.ConvergenceError` when there is no equilibrium.

    ``start``: the ``y_u(0)`` the warm solve from ``guess`` starts from (see
    :func:`~ctrqp.mechanics.shooting.solve_shape`; ``integrate(..., predict=True)`` passes
    the tangent predictor of :meth:`predicted`, which a loaded warm start from a shape with
    computed kinematics uses anyway).

    ``check_stability`` (default): an elastically unstable equilibrium raises an
    :class:`~ctrqp.errors.UnstableEquilibriumWarning` at construction. Without it (a control
    loop that records the stability itself, and the configurations derived from it) the
    Jacobi test waits until it is asked for, and where the kinematics came first it is read
    from their first-order pass (no integration of its own).
    """

    def __init__(self, robot: RobotDescription, q: ArrayLike,
                 wrench: ArrayLike | None = None, *,
                 guess: Shape | None = None, check_stability: bool = True,
                 start: np.ndarray | None = None) -> None:
        self.robot = robot
        self.check_stability = check_stability
        self.shape: Shape = solve_shape(robot, q, wrench, guess=guess,
                                        check_stability=check_stability, start=start)
        self._cache: list[Kinematics] = []

    def __repr__(self) -> str:
        return (f"Configuration(q={np.array2string(self.q, precision=5)}, wrench="
                f"{np.array2string(self.wrench, precision=4)})")

    @property
    def q(self) -> np.ndarray:
        """The joint vector ``[alpha_1, beta_1, ..., alpha_n, beta_n]`` (rad, m)."""
        return self.shape.q

    @property
    def wrench(self) -> np.ndarray:
        """The tip wrench ``[F, L]`` (N, N m, world frame)."""
        return self.shape.wrench

    @property
    def tip(self) -> np.ndarray:
        """The tip position (m)."""
        return self.shape.tip_position

    def kinematics(self, hessians: Hessians = False, points: Sequence[float] = (), *,
                   stability: bool = False) -> Kinematics:
        """Jacobians (and with ``hessians`` their q-derivatives; ``"J"``: of ``J`` alone, see
        :data:`~ctrqp.derivatives.JACOBIAN_ONLY`) at the shape, with the body
        points ``points`` (arc lengths, m) and, with ``stability``, the elastic stability
        measure and its q-gradient (:func:`~ctrqp.derivatives.with_stability`).

        Computed once and cached: a request that asks for no more than a cached result (no
        Hessians where it has them, points among its points) returns that result.
        """
        wanted = sorted(float(s) for s in points)
        for k, kin in enumerate(self._cache):
            if kin.covers(hessians) and _covers(kin.points, wanted):
                if stability and kin.stability_gradient is None:
                    kin = self._cache[k] = with_stability(kin)
                return kin
        kin = kinematics_at(self.shape, hessians=hessians, points=wanted)
        if stability:
            kin = with_stability(kin)
        self._cache = [kin, *self._cache][:CACHE_SIZE]
        return kin

    def predicted(self, dq: np.ndarray, dw: np.ndarray) -> np.ndarray | None:
        """The tangent predictor ``y_u(0) + d y_u(0)/d(q, w) [dq; dw]`` of the shooting unknowns
        after a change ``dq``, ``dw`` (first order along the branch,
        :meth:`Shape.predicted_y_u0 <ctrqp.mechanics.shape.Shape.predicted_y_u0>`), from the
        derivatives the kinematics kept on the shape; ``None`` where none were computed
        (:attr:`Shape.keeps_tangent <ctrqp.mechanics.shape.Shape.keeps_tangent>`).

        A loaded warm start from this shape begins there anyway once the kinematics were
        computed (:func:`~ctrqp.mechanics.shooting.solve_shape`). An unloaded one begins at
        the problem reduced to torsion, solved from the previous torsions: the loop does not
        pass the predictor there. Before that reduced start existed, starting the unloaded
        solves from the predictor changed no result beyond round-off at first, but the
        controllers' discrete decisions (active sets, re-planned steps) amplified a 1e-12
        difference of the warm start into another run (case 14 of the obstacle file, mild,
        seed 0: the largest tracking error 0.096 mm without it, 7.9 mm with it)."""
        if not self.shape.keeps_tangent:
            return None
        return self.shape.predicted_y_u0(self.q + dq, self.wrench + dw)

    def integrate(self, qdot: ArrayLike, dt: float, *, predict: bool = False) -> Configuration:
        """The configuration at ``q + qdot dt`` under the same wrench, warm-started from this
        shape (same equilibrium branch); loaded, from the tangent predictor where the
        kinematics were computed here. With ``predict``, unloaded too: the torsion-reduced
        start is then solved from the predicted torsions (the loop does not, see
        :meth:`predicted`).

        Raises :class:`~ctrqp.errors.ConfigurationError` naming the joint and the limit when
        the new joints leave the joint space (checked before any solve).
        """
        step = _checked_vector(qdot, self.robot.dof, "qdot") * check_dt(dt)
        q_new = self.q + step
        try:
            self.robot.check_q(q_new, strict=True)
        except ConfigurationError as exc:
            raise ConfigurationError(f"the step q + qdot dt leaves the joint space: {exc}"
                                     ) from None
        return Configuration(self.robot, q_new, self.wrench, guess=self.shape,
                             check_stability=self.check_stability,
                             start=self.predicted(step, np.zeros(6)) if predict else None)

    def with_wrench(self, wrench: ArrayLike | None, *, predict: bool = False) -> Configuration:
        """The same joints under another tip wrench, warm-started from this shape (under a
        load, from the tangent predictor where the kinematics were computed here; with
        ``predict``, the unloaded start too, as :meth:`integrate`)."""
        start = (self.predicted(np.zeros(self.robot.dof), check_wrench(wrench) - self.wrench)
                 if predict else None)
        return Configuration(self.robot, self.q, wrench, guess=self.shape,
                             check_stability=self.check_stability, start=start)


def _covers(have: np.ndarray, wanted: list[float]) -> bool:
    """Whether every arc length of ``wanted`` is among ``have`` (within the tolerance)."""
    if not wanted:
        return True
    if have.size == 0:
        return False
    return all(float(np.min(np.abs(have - s))) <= POINT_TOLERANCE for s in wanted)


def _checked_vector(value, size: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (size,) or not np.isfinite(arr).all():
        raise ConfigurationError(f"{name} must be {size} finite numbers, got {value!r}")
    return arr


def check_dt(dt) -> float:
    """A finite time step > 0 (s); raises :class:`~ctrqp.errors.ConfigurationError`."""
    try:
        x = float(dt)
    except (TypeError, ValueError):
        raise ConfigurationError(f"dt must be a number of seconds, got {dt!r}") from None
    if not (math.isfinite(x) and x > 0.0):
        raise ConfigurationError(f"dt must be finite and > 0 s, got {dt!r}")
    return x


@dataclass(frozen=True)
class BodyPoint:
    """Kinematics of one body point, looked up by arc length (see :func:`body_point`).

    ``J`` (6 x 2n spatial twist Jacobian), ``Jp`` (3 x 2n, ``dp/dq``), ``dJ`` / ``dJp`` their
    q-derivatives (``None`` without Hessians).
    """

    s: float
    position: np.ndarray
    rotation: np.ndarray
    J: np.ndarray
    Jp: np.ndarray
    dJ: np.ndarray | None = field(default=None, repr=False)
    dJp: np.ndarray | None = field(default=None, repr=False)

    @property
    def tangent(self) -> np.ndarray:
        """Backbone tangent ``R e3``."""
        return self.rotation[:, 2].copy()


def body_point(kin: Kinematics, s: float) -> BodyPoint:
    """Kinematics of the body point at arc length ``s`` (m) of ``kin``.

    Looks ``s`` up among ``kin.points`` (within :data:`POINT_TOLERANCE`); the tip
    ``s = s_e,1`` is also found when it was not requested. Raises
    :class:`~ctrqp.errors.ConfigurationError` when the kinematics lack that point (ask
    :meth:`Configuration.kinematics` for ``points=[s]``).
    """
    s = float(s)
    pts = np.asarray(kin.points)
    if pts.size:
        j = int(np.argmin(np.abs(pts - s)))
        if abs(pts[j] - s) <= POINT_TOLERANCE:
            return BodyPoint(
                s=float(pts[j]), position=kin.point_positions[j],
                rotation=kin.point_rotations[j], J=kin.point_J[j], Jp=kin.point_Jp[j],
                dJ=None if kin.point_dJ is None else kin.point_dJ[j],
                dJp=None if kin.point_dJp is None else kin.point_dJp[j])
    if abs(kin.shape.length - s) <= POINT_TOLERANCE:
        tip = kin.shape.tip
        return BodyPoint(s=kin.shape.length, position=tip[:3, 3].copy(),
                         rotation=tip[:3, :3].copy(), J=kin.J, Jp=kin.Jp, dJ=kin.dJ,
                         dJp=kin.dJp)
    raise ConfigurationError(
        f"the kinematics have no body point at s = {s:.9g} m (points: {pts.tolist()}); "
        "ask Configuration.kinematics(points=[s]) for it")
