"""Joint limits: the adaptive weight W(q) of Section IV-A and a hard-limit form for the QP."""

from __future__ import annotations

import numpy as np

from ctrqp.errors import ConfigurationError, TaskDefinitionError
from ctrqp.tasks.base import Inequality, Task, check_dt, check_gain, check_positive

__all__ = ["JointLimits", "limit_weights"]

_LAST: dict[str, tuple] = {}


def limit_weights(robot, q, *, derivative: bool = False) -> np.ndarray:
    """:func:`ctrqp.weights.joint_limit_weights` (or, with ``derivative``,
    :func:`~ctrqp.weights.joint_limit_weights_derivative`) with a one-entry cache, so that
    the tasks of one stack evaluated at the same ``q`` share it. Returns a fresh copy."""
    from ctrqp import weights

    key = "dw" if derivative else "w"
    q = np.asarray(q, dtype=np.float64)
    tag = (id(robot), q.tobytes())
    hit = _LAST.get(key)
    if hit is None or hit[0] != tag or hit[1] is not robot:
        fn = weights.joint_limit_weights_derivative if derivative else weights.joint_limit_weights
        hit = (tag, robot, fn(robot, q))
        _LAST[key] = hit
    return hit[2].copy()


class JointLimits(Task):
    """Keep the exposed lengths ``gamma_i`` inside ``[gamma_min, gamma_max]``.

    Two complementary forms, both on by default:

    ``adaptive`` -- the weight ``W(q) = diag([1, w_1, ..., 1, w_n])`` of eq. primary_cost
        (:func:`ctrqp.weights.joint_limit_weights`), which penalises ``beta_i``-dot as
        ``gamma_i`` nears a limit. Used by every solver.
    ``hard`` -- inequalities on ``q-dot``, linear because ``gamma-dot_i = beta-dot_i -
        beta-dot_{i+1}`` (``gamma-dot_n = beta-dot_n``), such that after a step ``dt``

            gamma_min + margin <= gamma_i + dt gamma-dot_i <= gamma_max - margin,
            beta_i + dt beta-dot_i <= 0,

        each as a velocity damper ``dt d-dot >= -gain d`` on the distance ``d`` to the limit,
        so a joint may close ``gain`` of its remaining distance per step (and is pushed back
        by ``gain`` of its excess when outside). Only the QP solver honours them.

    The lower limit ``gamma_min >= 0`` also keeps the tube ends in order (``s_e,i >= s_e,i+1``).
    ``ordering`` (on by default) keeps the base order ``beta_i <= beta_{i+1}`` of Section IV-A
    ("extending the inner tube too much"), i.e. the extra upper limit
    ``gamma_i <= l_i - l_{i+1}`` (tighter than ``gamma_max`` for the paper robot's tube 2:
    0.15 m).

    ``margin`` (m) keeps a step from landing exactly on a limit, where the adaptive weight is
    infinite; it must be below half of every tube's range.
    """

    type_name = "joint_limits"
    file_inputs = ("robot",)

    def __init__(self, robot, *, adaptive: bool = True, hard: bool = True,
                 margin: float = 1e-4, gain: float = 1.0, ordering: bool = True,
                 name: str = "joint_limits") -> None:
        super().__init__(name=name)
        if not (hasattr(robot, "gamma_limits") and hasattr(robot, "dof")):
            raise TaskDefinitionError(f"JointLimits needs a ctrqp Robot, got {robot!r}")
        self.robot = robot
        self.adaptive = bool(adaptive)
        self.hard = bool(hard)
        self.ordering = bool(ordering)
        self.margin = check_positive(margin, "JointLimits margin", allow_zero=True)
        self.gain = check_gain(gain, "JointLimits gain")
        lo, hi = robot.gamma_limits
        if self.hard and np.any(2.0 * self.margin >= hi - lo):
            raise TaskDefinitionError(
                f"JointLimits margin {self.margin} m leaves no room inside the limits "
                f"[{lo.tolist()}, {hi.tolist()}] m")
        self._rows = None
        if not (self.adaptive or self.hard):
            raise TaskDefinitionError("JointLimits with adaptive=False and hard=False does "
                                      "nothing")

    def _check(self, kin) -> np.ndarray:
        q = np.asarray(kin.q, dtype=np.float64)
        if q.shape != (self.robot.dof,):
            raise ConfigurationError(
                f"task {self.name!r} is for a {self.robot.dof}-joint robot, the kinematics "
                f"have {q.shape[0]} joints")
        return q

    def weight(self, kin) -> np.ndarray | None:
        if not self.adaptive:
            return None
        return np.diag(limit_weights(self.robot, self._check(kin)))

    def _structure(self):
        """Constant rows of the hard limits: ``G``, names, and for each row the limit kind."""
        if self._rows is not None:
            return self._rows
        robot, n = self.robot, self.robot.n
        lo, hi = robot.gamma_limits
        upper = hi - self.margin
        upper_name = [f"gamma_{i + 1}_max" for i in range(n)]
        if self.ordering:
            # beta_i <= beta_{i+1}  <=>  gamma_i <= l_i - l_{i+1}: a second upper limit
            span = robot.lengths[:-1] - robot.lengths[1:]
            for i in range(n - 1):
                if span[i] < upper[i]:
                    upper[i] = span[i]
                    upper_name[i] = f"beta_{i + 1}_order"
        rows, names, kind, index, limit = [], [], [], [], []
        for i in range(n):
            # gamma-dot_i = beta-dot_i - beta-dot_{i+1} (row vector over q-dot)
            g = np.zeros(robot.dof)
            g[2 * i + 1] = 1.0
            if i + 1 < n:
                g[2 * i + 3] = -1.0
            if np.isfinite(upper[i]):
                rows.append(g)
                names.append(upper_name[i])
                kind.append(1.0)  # h = k (upper - gamma_i) / dt
                index.append(i)
                limit.append(upper[i])
            rows.append(-g)
            names.append(f"gamma_{i + 1}_min")
            kind.append(-1.0)  # h = k (gamma_i - lower) / dt
            index.append(i)
            limit.append(lo[i] + self.margin)
            e = np.zeros(robot.dof)
            e[2 * i + 1] = 1.0
            rows.append(e)
            names.append(f"beta_{i + 1}_max")
            kind.append(0.0)  # h = -k beta_i / dt
            index.append(i)
            limit.append(0.0)
        self._rows = (np.array(rows), self.row_names(*names), np.array(kind),
                      np.array(index), np.array(limit))
        return self._rows

    def inequality(self, kin, dt) -> Inequality | None:
        if not self.hard:
            return None
        dt = check_dt(dt)
        q = self._check(kin)
        G, names, kind, index, limit = self._structure()
        ends = q[1::2] + self.robot.lengths
        gamma = ends.copy()
        gamma[:-1] -= ends[1:]
        beta = q[1::2]
        dist = np.where(kind > 0, limit - gamma[index],
                        np.where(kind < 0, gamma[index] - limit, -beta[index]))
        return Inequality(G=G, h=self.gain * dist / dt, names=names)
