"""Benchmark configuration sets: the honest one every ``ctrqp bench`` uses, and the old ones.

The **honest set** (:func:`honest_cases`) makes the benchmarks time the problems a controller
meets:

* at least :data:`OVERLAP_FRACTION` of the configurations have curved sections of two tubes
  that overlap (torsional coupling present; a configuration whose curved sections do not
  overlap has no torsion unloaded and zero Hessian entries -- the easy case);
* alternate configurations carry a random tip wrench (loaded and unloaded halves);
* each configuration comes with the previous control step's configuration, ``q - q-dot dt``
  with ``q-dot`` uniform within :data:`VELOCITY_LIMITS` and ``dt =`` :data:`DT` (the paper's
  control loop), whose solved shape is the warm start.

The velocity limits cover the per-step joint motions of the shipped scenarios
(``tests/data/regression.json``: 90th percentiles 0.005-0.08 rad and 0.9-9 mm per step,
medians 0.001-0.017 rad and 0.3-1.1 mm).

The **legacy sets** (``legacy=True`` in the benchmarks) are those of the first release: the
warm-start neighbour is ``q + NEIGHBOUR`` (every alpha and beta shifted alike, an exact
symmetry of the unloaded problem), drawn without regard to overlap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctrqp.errors import CtrqpError

VELOCITY_LIMITS = (0.05, 0.004)
"""Joint speed bounds (rad/s, m/s) of the warm-start step: ``|alpha-dot_i| <= 0.05`` and
``|beta-dot_i| <= 4 mm/s``, i.e. up to 0.025 rad and 2 mm per control step."""

DT = 0.5
"""Control period (s) of the paper's scenarios."""

OVERLAP_FRACTION = 0.75
"""Least fraction of honest configurations whose curved sections overlap."""

FORCE, MOMENT = 0.25, 5e-3
"""Bounds of the random tip wrench components (N, N m) of the loaded configurations."""

NEIGHBOUR = np.array([2e-3, 2e-4, 2e-3, 2e-4, 2e-3, 2e-4])
"""The legacy sets' joint offset of the warm-start neighbour of the paper robot (rad, m per
joint pair; :func:`neighbour` for any robot)."""


def neighbour(robot) -> np.ndarray:
    """:data:`NEIGHBOUR` for ``robot``'s ``2 n`` joints (the same offset per tube)."""
    return np.tile(NEIGHBOUR[:2], robot.n)


@dataclass(frozen=True)
class Case:
    """One benchmark configuration: joints ``q`` under the tip ``wrench``, warm-started from the
    solved shape at ``previous`` (the previous control step); ``overlap`` whether two curved
    sections overlap."""

    q: np.ndarray
    wrench: np.ndarray
    previous: np.ndarray
    overlap: bool

    @property
    def loaded(self) -> bool:
        """Whether the tip wrench is non-zero."""
        return bool(np.any(self.wrench != 0.0))


def overlapping(robot, q: np.ndarray) -> bool:
    """Whether the curved sections ``[max(0, s_t,i), s_e,i]`` of two tubes overlap on a length
    (the unloaded shape then has torsion unless the bending planes happen to align)."""
    tab = robot.tube_table
    beta = np.asarray(q)[1::2]
    ends = beta + tab[:, 4]
    starts = np.maximum(beta + tab[:, 3], 0.0)
    for i in range(robot.n):
        for j in range(i + 1, robot.n):
            if min(ends[i], ends[j]) - max(starts[i], starts[j]) > 0.0:
                return True
    return False


def _solves(robot, q, w) -> bool:
    try:
        robot.check_q(q, strict=True)
        robot.solve(q, w)
    except CtrqpError:  # out of the limits or no equilibrium found: not part of the set
        return False
    return True


def random_wrench(rng: np.random.Generator) -> np.ndarray:
    """A tip wrench with components uniform in ``+-FORCE`` (N) and ``+-MOMENT`` (N m)."""
    return np.r_[rng.uniform(-FORCE, FORCE, 3), rng.uniform(-MOMENT, MOMENT, 3)]


def control_step(robot, rng: np.random.Generator, dt: float = DT) -> np.ndarray:
    """A joint step ``q-dot dt`` with ``q-dot`` uniform within :data:`VELOCITY_LIMITS`."""
    dq = np.empty(robot.dof)
    dq[0::2] = rng.uniform(-1.0, 1.0, robot.n) * VELOCITY_LIMITS[0] * dt
    dq[1::2] = rng.uniform(-1.0, 1.0, robot.n) * VELOCITY_LIMITS[1] * dt
    return dq


def honest_cases(robot, samples: int, seed: int, *, loaded: bool = True,
                 gamma_range: tuple[float, float] | None = None) -> list[Case]:
    """``samples`` honest configurations (see the module notes), deterministic in ``seed``.

    Configurations whose curved sections do not overlap are accepted only while they stay
    below ``1 - OVERLAP_FRACTION`` of the set; with ``loaded`` every other one carries a
    :func:`random_wrench`. Both the configuration and its previous step must lie within the
    joint limits and solve cold.
    """
    rng = np.random.default_rng(seed)
    cap = int(np.floor((1.0 - OVERLAP_FRACTION) * samples))
    out: list[Case] = []
    plain = 0
    while len(out) < samples:
        q = robot.random_q(rng, gamma_range=gamma_range)
        w = random_wrench(rng) if loaded and len(out) % 2 == 1 else np.zeros(6)
        previous = q - control_step(robot, rng)
        overlap = overlapping(robot, q)
        if not overlap and plain >= cap:
            continue
        if not (_solves(robot, previous, w) and _solves(robot, q, w)):
            continue
        plain += not overlap
        out.append(Case(q=q, wrench=w, previous=previous, overlap=overlap))
    return out


def legacy_cases(robot, samples: int, seed: int, *, loaded: bool) -> list[Case]:
    """The first release's sets: random valid joints, every other one loaded (``loaded``),
    the neighbour ``q + NEIGHBOUR`` as warm start (only pairs that both solve)."""
    rng = np.random.default_rng(seed)
    out: list[Case] = []
    while len(out) < samples:
        q = robot.random_q(rng)
        w = random_wrench(rng) if loaded and len(out) % 2 == 1 else np.zeros(6)
        try:
            robot.solve(q, w)
            robot.solve(q + neighbour(robot), w)
        except CtrqpError:
            continue
        out.append(Case(q=q, wrench=w, previous=q + neighbour(robot),
                        overlap=overlapping(robot, q)))
    return out


def fractions(cases: list[Case]) -> dict:
    """Fractions of the set with overlapping curved sections and with a tip wrench."""
    n = max(len(cases), 1)
    return {"overlap": sum(c.overlap for c in cases) / n,
            "loaded": sum(c.loaded for c in cases) / n}


def describe(cases: list[Case]) -> str:
    """One line with :func:`fractions` of the set."""
    f = fractions(cases)
    return (f"{len(cases)} configurations: {100 * f['overlap']:.0f} % with overlapping curved "
            f"sections, {100 * f['loaded']:.0f} % loaded")


__all__ = ["DT", "NEIGHBOUR", "OVERLAP_FRACTION", "VELOCITY_LIMITS", "Case", "control_step",
           "describe", "fractions", "honest_cases", "legacy_cases", "neighbour", "overlapping",
           "random_wrench"]
