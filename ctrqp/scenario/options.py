"""Keyword options of task and controller entries, checked against the constructor's types.

A ``[[tasks]]`` or ``[[controllers]]`` entry passes its keys to the class's constructor; each
key must be one of its keyword parameters (the unknown ones are answered with the allowed
keys and a close match) and its value must have the parameter's annotated type, as TOML
gives it: ``bool`` only from TOML booleans, numbers only from TOML numbers (never a
boolean or a string), strings from strings (one of the choices of a ``Literal``), lists of
numbers for array parameters. :func:`describe` gives the same information as text, for the
task-file reference.
"""

from __future__ import annotations

import inspect
import math
import types
import typing
from typing import Any, Literal, Union

import numpy as np

from ctrqp.scenario.table import Table, close_match

__all__ = ["allowed_options", "check_value", "describe", "option_hints", "typed_options"]


def option_hints(cls) -> dict[str, Any]:
    """The annotated types of ``cls``'s constructor parameters (``numpy.typing.ArrayLike``
    read as a list of numbers)."""
    return typing.get_type_hints(cls.__init__, localns={"ArrayLike": _Array})


class _Array:
    """Stands for ``numpy.typing.ArrayLike`` in the checks: a list of numbers."""


def allowed_options(cls, reserved: set[str] | frozenset[str] = frozenset()) -> list[str]:
    """The keyword parameters of ``cls``'s constructor, those in ``reserved`` left out."""
    params = inspect.signature(cls.__init__).parameters
    return sorted(p for p, v in params.items() if p not in reserved and p != "self"
                  and v.kind in (v.KEYWORD_ONLY, v.POSITIONAL_OR_KEYWORD))


def _members(hint) -> tuple:
    origin = typing.get_origin(hint)
    if origin is Union or origin is types.UnionType:
        return tuple(a for a in typing.get_args(hint) if a is not type(None))
    return (hint,)


def _numbers(value) -> bool:
    if isinstance(value, list):
        return len(value) > 0 and all(_numbers(v) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(
        value)


def _matches(value, hint) -> bool:
    if hint is Any or hint is object:
        return True
    if typing.get_origin(hint) is Literal:
        return isinstance(value, str) and value in typing.get_args(hint)
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return _numbers(value) and not isinstance(value, list)
    if hint is str:
        return isinstance(value, str)
    if isinstance(hint, type) and hasattr(hint, "type_name"):  # a task: by its name
        return isinstance(value, str)
    return _numbers(value)  # arrays, sequences, other objects given as numbers


def describe(hint) -> str:
    """The type a task-file key takes, in words."""
    words = []
    for h in _members(hint):
        if typing.get_origin(h) is Literal:
            words.append("one of " + ", ".join(repr(a) for a in typing.get_args(h)))
        elif h is bool:
            words.append("true or false")
        elif h is int:
            words.append("an integer")
        elif h is float:
            words.append("a number")
        elif h is str:
            words.append("a string")
        elif isinstance(h, type) and hasattr(h, "type_name"):
            words.append(f"the name of an earlier {h.type_name} task")
        else:
            words.append("a list of numbers")
    return " or ".join(dict.fromkeys(words))


def check_value(t: Table, key: str, value, hint) -> None:
    """Raise the table's error when ``value`` does not have the type ``hint``."""
    if not any(_matches(value, h) for h in _members(hint)):
        raise t.error(key, f"must be {describe(hint)}, got {value!r}")


def typed_options(t: Table, cls, reserved: set[str], what: str) -> dict[str, Any]:
    """Consume the rest of ``t`` as keyword options of ``cls`` (refusing ``reserved``)."""
    allowed = allowed_options(cls, reserved)
    hints = option_hints(cls)
    options = {}
    for key in list(t.data):
        if key in reserved:
            raise t.error(key, f"is set by the scenario for a {what}; remove it")
        if key not in allowed:
            raise t.error(key, f"unknown option of a {what} (allowed: {', '.join(allowed)})"
                               f"{close_match(key, allowed)}")
        value = t.raw(key)
        if key in hints:
            check_value(t, key, value, hints[key])
        options[key] = np.asarray(value, dtype=float).tolist() if isinstance(value, list) \
            else value
    t.done()
    return options
