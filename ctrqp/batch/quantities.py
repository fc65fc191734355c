"""The quantities a batch evaluation can return: one registry with each quantity's row shape,
unit, the derivative order it needs and how it is computed from a solved configuration.

=================  ==============  =====================================================
name               row shape       what
=================  ==============  =====================================================
``tip``            (3,)            tip position ``p(s_e,1)`` (m)
``rotation``       (3, 3)          tip frame ``R(s_e,1)``
``J``              (6, 2n)         spatial Jacobian (:attr:`ctrqp.derivatives.Kinematics.J`)
``C``              (6, 6)          compliance (columns for the wrench ``[F, L]``)
``dJ``             (6, 2n, 2n)     ``dJ[:, :, k] = dJ/dq_k`` (the Hessian set)
``dC``             (6, 6, 2n)      ``dC[:, :, k] = dC/dq_k`` (the Hessian set)
``vmi``            ()              tip VMI ``sqrt(det(Jp Jp^T))`` (m^3, as
                                   :data:`ctrqp.indices.INDICES` ``"vmi"``)
``cmi``            ()              compliance index ``sqrt(det(Cp Cp^T))`` of the force
                                   columns ``Cp = Cp[:, :3]`` (m^3/N^3)
``oriented_vmi``   ()              ``[rho^T (Jp Jp^T)^-1 rho]^-1/2`` along a direction
                                   ``rho`` (3,) given in ``directions`` (m)
``oriented_cmi``   ()              ``[nu^T (Cp Cp^T)^-1 nu]^-1/2`` along ``nu`` (3,) (m/N)
``stability``      ()              elastic stability measure (:attr:`Shape.stability`)
``condition``      ()              condition number of ``B_u`` (:attr:`Shape.bc_condition`)
=================  ==============  =====================================================

Every evaluation also returns ``status`` (int8, :mod:`ctrqp.batch.status`), ``converged``
(bool) and ``residual`` (the scaled boundary residual, 1/m).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ctrqp import manipulability as mp
from ctrqp.errors import BatchError

__all__ = ["ALWAYS", "QUANTITIES", "Quantity", "check_quantities", "columns", "order_needed"]

SHAPE, FIRST, SECOND = 0, 1, 2
"""Derivative orders: the solved shape alone, J and C, and the Hessian set."""


@dataclass(frozen=True)
class Quantity:
    """A batch quantity: ``shape(n)`` gives its row shape for ``n`` tubes, ``order`` the
    derivative order it needs (0 shape, 1 J / C, 2 Hessians), ``compute(shape, kin, rho)``
    its value for one row (``kin`` is ``None`` at order 0, ``rho`` the direction of an
    oriented index)."""

    name: str
    shape: Callable[[int], tuple[int, ...]]
    order: int
    compute: Callable[[Any, Any, Any], Any]
    unit: str
    doc: str
    direction: bool = False


def _tip(shape, kin, rho):
    return shape.positions[-1]


def _rotation(shape, kin, rho):
    return shape.rotations[-1]


QUANTITIES: dict[str, Quantity] = {q.name: q for q in (
    Quantity("tip", lambda n: (3,), SHAPE, _tip, "m", "tip position"),
    Quantity("rotation", lambda n: (3, 3), SHAPE, _rotation, "", "tip frame"),
    Quantity("J", lambda n: (6, 2 * n), FIRST, lambda s, k, r: k.J, "m, rad per (rad, m)",
             "spatial Jacobian"),
    Quantity("C", lambda n: (6, 6), FIRST, lambda s, k, r: k.C, "m/N, rad/(N m)",
             "compliance"),
    Quantity("dJ", lambda n: (6, 2 * n, 2 * n), SECOND, lambda s, k, r: k.dJ, "",
             "q-derivatives of J"),
    Quantity("dC", lambda n: (6, 6, 2 * n), SECOND, lambda s, k, r: k.dC, "",
             "q-derivatives of C"),
    Quantity("vmi", lambda n: (), FIRST, lambda s, k, r: mp.vmi(k.Jp).value, "m^3",
             "tip VMI"),
    Quantity("cmi", lambda n: (), FIRST, lambda s, k, r: mp.cmi(k.Cp[:, :3]).value, "m^3/N^3",
             "tip compliance index"),
    Quantity("oriented_vmi", lambda n: (), FIRST,
             lambda s, k, r: mp.oriented_vmi(k.Jp, r).value, "m", "oriented tip VMI",
             direction=True),
    Quantity("oriented_cmi", lambda n: (), FIRST,
             lambda s, k, r: mp.oriented_cmi(k.Cp[:, :3], r).value, "m/N",
             "oriented tip compliance", direction=True),
    Quantity("stability", lambda n: (), SHAPE, lambda s, k, r: s.stability, "",
             "elastic stability measure"),
    Quantity("condition", lambda n: (), SHAPE, lambda s, k, r: s.bc_condition, "",
             "condition number of B_u"),
)}
"""The registry, by name."""

ALWAYS = ("status", "converged", "residual")
"""The columns every evaluation returns besides the quantities asked for."""


def check_quantities(quantities: Iterable[str] | str,
                     directions: Mapping[str, Any] | None) -> tuple[tuple[str, ...],
                                                                    dict[str, np.ndarray]]:
    """The quantity names (validated, duplicates removed, in the order given) and the unit
    directions of the oriented ones; :class:`BatchError` for an unknown name, a missing or
    zero direction, or a direction for a quantity not asked for."""
    names = (quantities,) if isinstance(quantities, str) else tuple(quantities)
    names = tuple(dict.fromkeys(names))
    for name in names:
        if name not in QUANTITIES:
            raise BatchError(f"unknown quantity {name!r} (available: {', '.join(QUANTITIES)})")
    given = dict(directions or {})
    out = {}
    for name in names:
        if not QUANTITIES[name].direction:
            continue
        if name not in given:
            raise BatchError(f"{name} needs a direction: directions={{{name!r}: [x, y, z]}}")
        d = np.asarray(given.pop(name), dtype=float)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or not np.linalg.norm(d) > 0:
            raise BatchError(f"the direction of {name} must be a finite non-zero 3-vector, "
                             f"got {d.tolist()}")
        out[name] = d / np.linalg.norm(d)
    if given:
        raise BatchError(f"directions given for quantities not asked for: {sorted(given)}")
    return names, out


def order_needed(names: Iterable[str]) -> int:
    """The highest derivative order the quantities ``names`` need."""
    return max((QUANTITIES[n].order for n in names), default=SHAPE)


def columns(names: Iterable[str], n: int, dof: int | None = None,
            with_q: bool = False) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """``{column: (row shape, dtype)}`` of an evaluation of ``names`` for ``n`` tubes (the
    quantities, then ``q`` when ``with_q``, then :data:`ALWAYS`)."""
    out: dict[str, tuple[tuple[int, ...], np.dtype]] = {
        name: (QUANTITIES[name].shape(n), np.dtype(np.float64)) for name in names}
    if with_q:
        out["q"] = ((2 * n if dof is None else dof,), np.dtype(np.float64))
    out["status"] = ((), np.dtype(np.int8))
    out["converged"] = ((), np.dtype(np.bool_))
    out["residual"] = ((), np.dtype(np.float64))
    return out
