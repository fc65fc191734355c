"""The indices recorded at every step of a run: one registry for the loop, the figures and
the rerun log.

An index is registered once (:func:`register_index`) with its name, how to compute it from
the kinematics at a state, its plot label and unit; :class:`ctrqp.recorder.Recorder` records
every registered index at every step, :mod:`ctrqp.plotting` labels it, :mod:`ctrqp.logging`
writes it to ``<controller>/metrics/<name>``, and a task file may name it as the scenario's
optimised index (``[metrics] index = "<name>"``). The built-in indices:

``vmi``
    tip VMI ``sqrt(det(Jp Jp^T))`` (eq. velo_manipul_def) of the tip position Jacobian;
``vmi_weighted``
    the same of ``Jp W^-1/2`` with the adaptive joint-limit weight (Section IV-B, scenario 1);
``oriented_vmi``
    oriented VMI (eq. oriented_VMI) at the backbone point closest to the obstacles, along
    ``rho = (R e3) x k`` (scenario 2; undefined without obstacles);
``oriented_cmi``
    oriented compliance (eq. compliance_definition) of ``Cp[:, :3]`` along the run's
    compliance direction (scenario 3);
``stability``
    the elastic stability measure of the equilibrium (:attr:`Shape.stability`: 1 for
    straight torsion-free tubes, zero at a bifurcation, negative when unstable).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ctrqp import manipulability as mp
from ctrqp.configuration import body_point
from ctrqp.derivatives import Kinematics
from ctrqp.errors import CtrqpError
from ctrqp.scene.queries import Contact
from ctrqp.weights import joint_limit_weights

__all__ = ["DEFAULT_INDEX", "INDICES", "RecordContext", "RecordedIndex", "index_names",
           "register_index"]


@dataclass(frozen=True)
class RecordContext:
    """What an index may use besides the kinematics: the run's compliance direction (unit,
    3,) and the point of interest (the contact closest to the obstacles, ``None`` without
    obstacles; its body point is among the kinematics' points)."""

    compliance_direction: np.ndarray
    contact: Contact | None


@dataclass(frozen=True)
class RecordedIndex:
    """A recorded index: ``compute(kin, context) -> float`` (NaN where undefined), its plot
    ``label`` (matplotlib mathtext allowed) and ``unit`` (``""`` if dimensionless), and the
    ``sense`` a scenario optimises it in by default (``"max"`` or ``"min"``)."""

    name: str
    compute: Callable[[Kinematics, RecordContext], float]
    label: str
    unit: str = ""
    sense: str = "max"

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise CtrqpError(f"an index name must be an identifier, got {self.name!r}")
        if self.sense not in ("max", "min"):
            raise CtrqpError(f"index sense must be 'max' or 'min', got {self.sense!r}")


INDICES: dict[str, RecordedIndex] = {}
"""The registry: every index recorded at every step, by name, in registration order."""

DEFAULT_INDEX = "vmi_weighted"
"""The compared index of a run whose stack climbs none (``index="auto"``, see
:func:`ctrqp.tasks.optimised_index`)."""


def register_index(index: RecordedIndex) -> RecordedIndex:
    """Add ``index`` to :data:`INDICES` (replacing one of the same name); returns it."""
    INDICES[index.name] = index
    return index


def index_names() -> tuple[str, ...]:
    """The registered index names."""
    return tuple(INDICES)


def _vmi(kin: Kinematics, ctx: RecordContext) -> float:
    return mp.vmi(kin.Jp).value


def _vmi_weighted(kin: Kinematics, ctx: RecordContext) -> float:
    return mp.vmi(kin.Jp, w=joint_limit_weights(kin.robot, kin.q)).value


def _oriented_vmi(kin: Kinematics, ctx: RecordContext) -> float:
    contact = ctx.contact
    if contact is None:
        return math.nan
    if not np.linalg.norm(contact.rho) > 0:
        return 0.0
    return mp.oriented_vmi(body_point(kin, contact.s).Jp, contact.rho).value


def _oriented_cmi(kin: Kinematics, ctx: RecordContext) -> float:
    return mp.oriented_cmi(kin.Cp[:, :3], ctx.compliance_direction).value


register_index(RecordedIndex("vmi", _vmi, r"tip VMI $\mu_v$", r"m$^3$ (per unit $|\dot q|$)"))
register_index(RecordedIndex("vmi_weighted", _vmi_weighted, r"weighted tip VMI $\mu_v(J_w)$",
                             r"m$^3$ (per unit $|\dot q|_W$)"))
register_index(RecordedIndex("oriented_vmi", _oriented_vmi,
                             r"oriented body VMI $\mu^d_{v}$ (closest point)",
                             r"m (per unit $|\dot q|$)"))
def _stability(kin: Kinematics, ctx: RecordContext) -> float:
    return kin.shape.stability


register_index(RecordedIndex("oriented_cmi", _oriented_cmi, r"oriented compliance $\mu^d_c$",
                             "m/N", sense="min"))
register_index(RecordedIndex("stability", _stability, r"elastic stability $S$",
                             "1 = straight, untwisted"))
