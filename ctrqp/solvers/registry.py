"""The solver registry: controller names -> solver classes, for ``make_solver``, task files
and the command line.

A solver class registers itself under a name with :func:`register_solver`; a spec
``"<name>"`` or ``"<name>:<argument>"`` (``qp:osqp``) then builds it, with the argument
passed to the class's :meth:`~ctrqp.solvers.base.Solver.from_spec` and keyword options to its
constructor. Adding a solver is one class plus one registration.
"""

from __future__ import annotations

import inspect
from typing import TYPE_CHECKING, TypeVar

from ctrqp.errors import SolverNotAvailable

if TYPE_CHECKING:
    from ctrqp.solvers.base import Solver

__all__ = ["SOLVERS", "make_solver", "parse_spec", "register_solver", "solver_options"]

SOLVERS: dict[str, type[Solver]] = {}
"""Registered solver classes by controller name, in registration order."""

S = TypeVar("S", bound="type[Solver]")


def register_solver(name: str):
    """Class decorator: register a :class:`~ctrqp.solvers.base.Solver` subclass as ``name``."""

    def decorate(cls: S) -> S:
        if not name.isidentifier() or name != name.lower():
            raise ValueError(f"a solver name must be a lower-case identifier, got {name!r}")
        SOLVERS[name] = cls
        return cls

    return decorate


def parse_spec(spec: str) -> tuple[str, str]:
    """``"qp:osqp"`` -> ``("qp", "osqp")``; ``"tsgp"`` -> ``("tsgp", "")``. Raises
    :class:`~ctrqp.errors.SolverNotAvailable` for an unknown controller name."""
    if not isinstance(spec, str):
        raise SolverNotAvailable(f"a controller spec must be a string, got {spec!r}")
    kind, _, argument = spec.strip().lower().partition(":")
    if kind not in SOLVERS:
        raise SolverNotAvailable(
            f"unknown controller {spec!r}: use one of {', '.join(SOLVERS)} (qp:<backend> for a "
            "QP backend)")
    return kind, argument


def solver_options(kind: str) -> tuple[str, ...]:
    """The keyword options the solver ``kind``'s constructor accepts."""
    params = inspect.signature(SOLVERS[kind].__init__).parameters
    return tuple(p for p, v in params.items() if p != "self"
                 and v.kind in (v.KEYWORD_ONLY, v.POSITIONAL_OR_KEYWORD))


def make_solver(spec: str, **options) -> Solver:
    """A solver from its spec (``"rr"``, ``"dls"``, ``"tsgp"``, ``"qp"``, ``"qp:<backend>"``,
    or any registered name), keyword ``options`` to its constructor. Raises
    :class:`~ctrqp.errors.SolverNotAvailable` for an unknown name or option."""
    kind, argument = parse_spec(spec)
    allowed = solver_options(kind)
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise SolverNotAvailable(
            f"{kind}: unknown option(s) {', '.join(unknown)} (allowed: {', '.join(allowed)})")
    return SOLVERS[kind].from_spec(argument, **options)
