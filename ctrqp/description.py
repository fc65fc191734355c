"""Robot description: tubes, material, joint limits and the joint space (no mechanics).

Conventions:

* SI units (m, rad, N, Pa). Tube 1 is the innermost.
* ``q = [alpha_1, beta_1, ..., alpha_n, beta_n]``; ``beta_i <= 0`` is the position of tube i's
  base behind the constraint plane at ``s = 0``; tube i ends at ``s_e,i = beta_i + l_i``.
* Exposed lengths ``gamma_i = s_e,i - s_e,i+1`` and ``gamma_n = s_e,n``.

This module imports nothing of ctrqp but its errors: the mechanics read a description through
its public :attr:`RobotDescription.tube_table` and joint-space helpers, and
:class:`ctrqp.robot.Robot` adds the mechanics entry points on top.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ctrqp.errors import ConfigurationError, RobotDefinitionError
from ctrqp.joint_space import JOINT_MARGIN, JointSpace, Kinks, valid_q

__all__ = ["DEFAULT_MAX_STEP", "ENDS_TOLERANCE", "JOINT_MARGIN", "JointSpace", "Kinks",
           "RobotDescription", "Tube", "joint_name", "joint_names"]


DEFAULT_MAX_STEP = 0.009
"""Default step bound (m) of the sixth-order fixed-step integrator (``STEP_BOUND`` of
:mod:`ctrqp.mechanics.core`, shrunk on strongly pre-curved segments); see the accuracy
study in the README."""

ENDS_TOLERANCE = 1e-12
"""Round-off (m) allowed where lengths are compared: an inner tube may end this much before
the next outer one and still count as ending with it (``beta_i = s_e,i - l_i`` is not exact
in floating point; the core then treats the two ends as equal), and an exposed length or a
base may pass its limit by this much."""


@dataclass(frozen=True)
class Tube:
    """One pre-curved super-elastic tube with planar pre-curvature ``u* = [kappa, 0, 0]``.

    Lengths in m, curvature in 1/m, moduli in Pa. ``gamma_min`` / ``gamma_max`` bound the
    tube's exposed length (the paper's joint limits).
    """

    inner_diameter: float
    outer_diameter: float
    straight_length: float
    curved_length: float
    curvature: float
    youngs_modulus: float
    shear_modulus: float
    gamma_min: float = 0.0
    gamma_max: float = math.inf

    def __post_init__(self) -> None:
        for name in ("inner_diameter", "outer_diameter", "straight_length", "curved_length",
                     "curvature", "youngs_modulus", "shear_modulus", "gamma_min"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(
                    float(value)):
                raise RobotDefinitionError(f"{name} must be a finite number, got {value!r}")
        if isinstance(self.gamma_max, (int, float, np.floating)) and math.isnan(self.gamma_max):
            raise RobotDefinitionError("gamma_max must not be NaN")
        if self.inner_diameter < 0:
            raise RobotDefinitionError(f"inner_diameter must be >= 0, got {self.inner_diameter}")
        if self.inner_diameter >= self.outer_diameter:
            raise RobotDefinitionError(
                f"inner diameter {self.inner_diameter} must be below the outer diameter "
                f"{self.outer_diameter}")
        for name in ("straight_length", "curved_length", "youngs_modulus", "shear_modulus"):
            if getattr(self, name) <= 0:
                raise RobotDefinitionError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.curvature < 0:
            raise RobotDefinitionError(
                f"curvature must be >= 0 (the bending plane is set by alpha), got {self.curvature}")
        with np.errstate(over="ignore", under="ignore"):
            derived = [float(np.float64(self.outer_diameter) ** 4 * self.youngs_modulus),
                       float(np.float64(self.outer_diameter) ** 4 * self.shear_modulus),
                       self.bending_stiffness, self.torsional_stiffness]
        if not all(math.isfinite(v) and v > 0.0 for v in derived):
            raise RobotDefinitionError(
                f"bending/torsional stiffness over- or underflows for outer diameter "
                f"{self.outer_diameter}, inner diameter {self.inner_diameter} and moduli "
                f"{self.youngs_modulus}, {self.shear_modulus}")
        if self.gamma_min < 0 or not self.gamma_min < self.gamma_max:
            raise RobotDefinitionError(
                f"joint limits need 0 <= gamma_min < gamma_max, got [{self.gamma_min}, "
                f"{self.gamma_max}]")

    @property
    def length(self) -> float:
        """Total length ``l_i = l_s,i + l_c,i`` (m)."""
        return self.straight_length + self.curved_length

    @property
    def second_moment(self) -> float:
        """Second moment of area ``I_i = pi (OD^4 - ID^4) / 64`` (m^4)."""
        return math.pi * (self.outer_diameter**4 - self.inner_diameter**4) / 64.0

    @property
    def polar_moment(self) -> float:
        """Polar moment ``J_i = 2 I_i`` (m^4)."""
        return 2.0 * self.second_moment

    @property
    def bending_stiffness(self) -> float:
        """``E I_i`` (N m^2)."""
        return self.youngs_modulus * self.second_moment

    @property
    def torsional_stiffness(self) -> float:
        """``G J_i`` (N m^2)."""
        return self.shear_modulus * self.polar_moment


@dataclass(frozen=True)
class RobotDescription:
    """A concentric tube robot's description: tubes innermost first, the integration grid.

    ``max_step`` (m) sets the fixed grid of the numerical core's sixth-order Runge-Kutta
    integrator: each segment between breakpoints gets about ``length / max_step`` steps, more
    where a strongly pre-curved tube is curved (see :mod:`ctrqp.mechanics.core`); the default
    is chosen from the accuracy study in the README. ``ordered_bases`` makes the base order
    ``beta_i <= beta_{i+1}`` part of the joint space (the paper's "extending the inner tube
    too much", Section IV-A; the tube carriages of a real robot cannot pass each other).
    """

    tubes: tuple[Tube, ...]
    max_step: float = DEFAULT_MAX_STEP
    name: str = "robot"
    ordered_bases: bool = True
    tube_table: np.ndarray = field(init=False, repr=False, compare=False)
    """Read-only ``n x 5`` table of what the mechanics need, one row per tube (innermost
    first): ``[E I, G J, kappa, l_s, l]`` (N m^2, N m^2, 1/m, m, m)."""

    def __post_init__(self) -> None:
        tubes = tuple(self.tubes)
        object.__setattr__(self, "tubes", tubes)
        if len(tubes) < 1:
            raise RobotDefinitionError("a robot needs at least one tube")
        for k, tube in enumerate(tubes, start=1):
            if not isinstance(tube, Tube):
                raise RobotDefinitionError(f"tube {k} is not a Tube: {tube!r}")
        for k in range(len(tubes) - 1):
            inner, outer = tubes[k], tubes[k + 1]
            if inner.outer_diameter > outer.inner_diameter:
                raise RobotDefinitionError(
                    f"tubes {k + 1} and {k + 2} do not nest: outer diameter of tube {k + 1} "
                    f"({inner.outer_diameter}) exceeds inner diameter of tube {k + 2} "
                    f"({outer.inner_diameter})")
        if not (isinstance(self.max_step, (int, float, np.floating)) and 0.0 < self.max_step
                < math.inf):
            raise RobotDefinitionError(f"max_step must be a positive length (m), got "
                                       f"{self.max_step!r}")
        params = np.array([[t.bending_stiffness, t.torsional_stiffness, t.curvature,
                            t.straight_length, t.length] for t in tubes], dtype=np.float64)
        params.setflags(write=False)
        object.__setattr__(self, "tube_table", params)

    def __setstate__(self, state: dict) -> None:
        """Unpickled (in a worker process): the tube table read-only again, so that the
        kernels run the code compiled for it instead of loading another specialisation."""
        self.__dict__.update(state)
        self.tube_table.setflags(write=False)

    # ----------------------------------------------------------------- joint space helpers
    @property
    def n(self) -> int:
        """Number of tubes."""
        return len(self.tubes)

    @property
    def dof(self) -> int:
        """Number of joints ``2 n``."""
        return 2 * len(self.tubes)

    @property
    def lengths(self) -> np.ndarray:
        """Tube lengths ``l_i`` (m)."""
        return self.tube_table[:, 4].copy()

    @functools.cached_property
    def gamma_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """``(gamma_min, gamma_max)`` arrays (m; read-only)."""
        lo = np.array([t.gamma_min for t in self.tubes], dtype=np.float64)
        hi = np.array([t.gamma_max for t in self.tubes], dtype=np.float64)
        lo.setflags(write=False)
        hi.setflags(write=False)
        return lo, hi

    @property
    def gamma_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The joint space of the exposed lengths as a box ``(lo, hi)`` (m).

        ``lo = gamma_min``; ``hi = gamma_max``, and with :attr:`ordered_bases` also
        ``gamma_i <= l_i - l_{i+1}`` (``l_{n+1} = 0``), which is the base order
        ``beta_i <= beta_{i+1}`` and ``beta_n <= 0``; ordered bases then imply every
        ``beta_i <= 0``, so that in the coordinates ``(alpha, gamma)`` the joint space is exactly
        this box (Section IV-A; Grassmann et al. 2024 use the same change of coordinates).
        """
        lo, hi = self.gamma_limits
        if self.ordered_bases:
            span = self.lengths - np.r_[self.lengths[1:], 0.0]
            hi = np.minimum(hi, span)
        return lo, hi

    @functools.cached_property
    def joint_space(self) -> JointSpace:
        """The joint space of :meth:`check_q` with ``strict`` as a polytope (see
        :class:`JointSpace`)."""
        n, dof = self.n, self.dof
        D = np.zeros((n, dof))  # gamma = D q + e
        for i in range(n):
            D[i, 2 * i + 1] = 1.0
            if i + 1 < n:
                D[i, 2 * i + 3] = -1.0
        e = self.lengths - np.r_[self.lengths[1:], 0.0]
        lo, hi = self.gamma_bounds if self.ordered_bases else self.gamma_limits
        rows = [-D, D]
        c = [e - lo, hi - e]
        names = [f"gamma_{i + 1}_min" for i in range(n)] + [f"gamma_{i + 1}_max" for i in range(n)]
        if not self.ordered_bases:
            rows.append(np.eye(dof)[1::2])
            c.append(np.zeros(n))
            names += [f"beta_{i + 1}_max" for i in range(n)]
        G, cc = np.vstack(rows), np.concatenate(c)
        keep = np.isfinite(cc)
        return JointSpace(G[keep], cc[keep], tuple(nm for nm, k in zip(names, keep, strict=True)
                                                   if k))

    @functools.cached_property
    def kinks(self) -> Kinks:
        """Where the forward map has kinks (see :class:`Kinks`)."""
        rows, e, names = [], [], []
        table = self.tube_table
        for i in range(self.n):
            row = np.zeros(self.dof)
            row[2 * i + 1] = 1.0
            rows.append(row)
            e.append(table[i, 3])
            names.append(f"transition_{i + 1}=base")
            for j in range(i + 1, self.n):
                row = np.zeros(self.dof)
                row[2 * i + 1], row[2 * j + 1] = 1.0, -1.0
                rows.append(row)
                e.append(table[i, 3] - table[j, 4])
                names.append(f"transition_{i + 1}=end_{j + 1}")
        return Kinks(np.array(rows), np.array(e), tuple(names))

    def check_q(self, q: ArrayLike, *, strict: bool = False) -> np.ndarray:
        """Validate a joint vector and return it as a float array.

        Raises :class:`ConfigurationError` for a wrong length, NaN/inf, ``beta_i > 0``, tube
        ends out of order (``s_e,1 >= s_e,2 >= ... > 0`` must hold) and, with ``strict`` (the
        joint space of the paper's Section IV-A), exposed lengths outside
        ``[gamma_min, gamma_max]`` and, with :attr:`ordered_bases`, bases out of order
        (``beta_i > beta_{i+1}``).
        """
        arr = np.asarray(q, dtype=np.float64)
        if arr.shape != (self.dof,):
            raise ConfigurationError(
                f"q must have {self.dof} entries [alpha_1, beta_1, ..., alpha_n, beta_n], got "
                f"shape {arr.shape}")
        if not valid_q(arr, self.tube_table, ENDS_TOLERANCE):
            _refuse_q(arr, self.tube_table[:, 4])
        if strict:
            self._check_limits(arr)
        return arr

    def _check_limits(self, q: np.ndarray) -> None:
        gamma = self.exposed_lengths(q, check=False)
        _check_box(gamma, *self.gamma_limits, "its limits")
        if self.ordered_bases:
            betas = q[1::2]
            for i in range(self.n - 1):
                if betas[i] > betas[i + 1] + ENDS_TOLERANCE:
                    raise ConfigurationError(
                        f"bases out of order: beta_{i + 1} = {betas[i]:.6g} m > beta_{i + 2} = "
                        f"{betas[i + 1]:.6g} m (tube {i + 1}'s base would pass tube {i + 2}'s; "
                        f"gamma_{i + 1} = {gamma[i]:.6g} m > l_{i + 1} - l_{i + 2})")

    def exposed_lengths(self, q: ArrayLike, *, check: bool = True) -> np.ndarray:
        """Exposed lengths ``gamma_i = s_e,i - s_e,i+1`` (``gamma_n = s_e,n``) of ``q`` (m)."""
        arr = self.check_q(q) if check else np.asarray(q, dtype=np.float64)
        ends = arr[1::2] + self.lengths
        gamma = ends.copy()
        gamma[:-1] -= ends[1:]
        return gamma

    def q_from(self, alpha: ArrayLike, gamma: ArrayLike, *,
               strict: bool = False) -> np.ndarray:
        """Joint vector from base rotations ``alpha`` (rad) and exposed lengths ``gamma`` (m)."""
        alpha = np.asarray(alpha, dtype=np.float64)
        gamma = np.asarray(gamma, dtype=np.float64)
        if alpha.shape != (self.n,) or gamma.shape != (self.n,):
            raise ConfigurationError(
                f"alpha and gamma need {self.n} entries each, got {alpha.shape} and {gamma.shape}")
        if not (np.isfinite(alpha).all() and np.isfinite(gamma).all()):
            raise ConfigurationError(f"alpha and gamma must be finite, got {alpha}, {gamma}")
        if np.any(gamma < 0.0) or gamma[-1] <= 0.0 or np.any(gamma > self.lengths):
            raise ConfigurationError(f"exposed lengths must be >= 0 (the outermost > 0) and "
                                     f"at most the tube lengths {self.lengths}, got {gamma}")
        if strict:
            _check_box(gamma, *self.gamma_bounds, "the joint space")
        ends = np.cumsum(gamma[::-1])[::-1]
        q = np.empty(self.dof)
        q[0::2] = alpha
        q[1::2] = ends - self.lengths
        return self.check_q(q, strict=strict)

    def _sample_bounds(self, gamma_range: tuple[float, float] | None) -> tuple[np.ndarray,
                                                                              np.ndarray]:
        lo, hi = self.gamma_bounds
        if gamma_range is not None:
            lo = np.maximum(lo, gamma_range[0])
            hi = np.minimum(hi, gamma_range[1])
        hi = np.minimum(hi, self.lengths)
        if np.any(lo > hi):
            raise ConfigurationError(f"no exposed lengths in [{lo.tolist()}, {hi.tolist()}] m")
        return lo, hi

    def random_q(self, rng: np.random.Generator, *, gamma_range: tuple[float, float] | None = None,
                 alpha_range: tuple[float, float] = (-math.pi, math.pi)) -> np.ndarray:
        """A random joint vector of the joint space: uniform alphas and exposed lengths within
        :attr:`gamma_bounds` (intersected with ``gamma_range``), with every ``beta_i <= 0``."""
        lo, hi = self._sample_bounds(gamma_range)
        for _ in range(1000):
            gamma = rng.uniform(lo, hi)
            ends = np.cumsum(gamma[::-1])[::-1]
            if np.all(ends <= self.lengths):
                return self.q_from(rng.uniform(*alpha_range, size=self.n), gamma)
        raise ConfigurationError("could not sample exposed lengths that fit the tube lengths")

    def random_qs(self, rng: np.random.Generator, count: int, *,
                  gamma_range: tuple[float, float] | None = None,
                  alpha_range: tuple[float, float] = (-math.pi, math.pi)) -> np.ndarray:
        """``count`` joint vectors (``count x 2n``), bit for bit those of ``count`` calls of
        :meth:`random_q` with ``rng`` (and ``rng`` left in the same state), drawn at once
        where no sample is rejected (with :attr:`ordered_bases` none is), else one by one."""
        lo, hi = self._sample_bounds(gamma_range)
        n = self.n
        state = rng.bit_generator.state
        u = rng.random((count, 2 * n))
        gamma = lo + (hi - lo) * u[:, :n]
        ends = np.cumsum(gamma[:, ::-1], axis=1)[:, ::-1]
        if not np.all(ends <= self.lengths):
            rng.bit_generator.state = state
            return np.array([self.random_q(rng, gamma_range=gamma_range,
                                           alpha_range=alpha_range) for _ in range(count)])
        q = np.empty((count, self.dof))
        q[:, 0::2] = alpha_range[0] + (alpha_range[1] - alpha_range[0]) * u[:, n:]
        q[:, 1::2] = ends - self.lengths
        return q


def _refuse_q(q: np.ndarray, lengths: np.ndarray) -> None:
    """Raise for why ``q`` fails :func:`~ctrqp.joint_space.valid_q` (the first reason)."""
    if not np.isfinite(q).all():
        bad = [k for k in range(q.shape[0]) if not np.isfinite(q[k])]
        raise ConfigurationError(f"q has non-finite entries at indices {bad}: {q}")
    betas = q[1::2]
    ends = betas + lengths
    for i, beta in enumerate(betas, start=1):
        if beta > 0.0:
            raise ConfigurationError(
                f"beta_{i} = {beta:.6g} m > 0: a tube base cannot pass the constraint plane")
    if ends[-1] <= 0.0:
        raise ConfigurationError(
            f"tube {len(ends)} ends at s = {ends[-1]:.6g} m <= 0: nothing is exposed")
    for i in range(len(ends) - 1):
        if ends[i] < ends[i + 1] - ENDS_TOLERANCE:
            raise ConfigurationError(
                f"tube ends out of order: tube {i + 1} ends at {ends[i]:.6g} m before "
                f"tube {i + 2} at {ends[i + 1]:.6g} m (inner tubes must extend further)")


def _check_box(gamma: np.ndarray, lo: np.ndarray, hi: np.ndarray, what: str) -> None:
    """Raise :class:`ConfigurationError` naming the first exposed length outside
    ``[lo, hi]`` (with the round-off allowance)."""
    for i in range(gamma.shape[0]):
        if not lo[i] - ENDS_TOLERANCE <= gamma[i] <= hi[i] + ENDS_TOLERANCE:
            raise ConfigurationError(
                f"exposed length gamma_{i + 1} = {gamma[i]:.6g} m outside {what} "
                f"[{lo[i]:.6g}, {hi[i]:.6g}] m")


def joint_name(k: int) -> str:
    """``alpha_i`` / ``beta_i`` for index ``k`` of ``q``."""
    return f"{'alpha' if k % 2 == 0 else 'beta'}_{k // 2 + 1}"


def joint_names(dof: int) -> list[str]:
    """``[alpha_1, beta_1, ..., alpha_n, beta_n]`` for ``dof = 2 n`` joints."""
    return [joint_name(k) for k in range(dof)]
