"""Cases of ``ctrqp bench scenarios`` by name: ``"SCENARIO:TIER:SEED:N"``, as the benchmark's
table lists them (``ctrqp compare --case``, ``examples/velocity_limits.py``)."""

from __future__ import annotations

from ctrqp.bench.scenarios import SCENARIOS, TIERS, draw
from ctrqp.scenario import Scenario

__all__ = ["case"]


def case(spec: str) -> Scenario:
    """The case ``"SCENARIO:TIER:SEED:N"`` (as the benchmark's table names them) drawn by
    :func:`~ctrqp.bench.scenarios.draw`; :class:`ValueError` says what is wrong with a bad
    ``spec``."""
    parts = spec.split(":")
    if len(parts) != 4 or parts[0] not in SCENARIOS or parts[1] not in TIERS:
        raise ValueError(f"must be SCENARIO:TIER:SEED:N with SCENARIO one of "
                         f"{', '.join(SCENARIOS)} and TIER one of {', '.join(TIERS)}, got "
                         f"{spec!r}")
    try:
        seed, number = int(parts[2]), int(parts[3])
    except ValueError:
        raise ValueError(f"SEED and N must be integers, got {spec!r}") from None
    if number < 0:
        raise ValueError(f"N must be >= 0, got {number}")
    return draw(parts[0], parts[1], seed, number)[0]
