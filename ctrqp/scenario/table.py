"""The strict reader of task-file tables: typed getters that name the file, the table path and
the key in every error, and refuse leftover keys."""

from __future__ import annotations

import difflib
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ctrqp.errors import ScenarioError

__all__ = ["Table", "close_match", "list_of_tables"]


def close_match(name: str, allowed: list[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest allowed name, or ``""``."""
    match = difflib.get_close_matches(name, allowed, n=1, cutoff=0.6)
    return f"; did you mean {match[0]!r}?" if match else ""


class Table:
    """A TOML table being consumed key by key; leftovers are errors."""

    def __init__(self, source: str, path: str, data: Any):
        self.source = source
        self.path = path
        if not isinstance(data, dict):
            raise ScenarioError(f"{source}: {path or 'file'}: must be a table, got "
                                f"{type(data).__name__}")
        self.data = dict(data)
        self.asked: list[str] = []

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str | None, reason: str) -> ScenarioError:
        where = self.key(name) if name is not None else (self.path or "file")
        return ScenarioError(f"{self.source}: {where}: {reason}")

    def has(self, name: str) -> bool:
        self.asked.append(name)
        return name in self.data

    def raw(self, name: str, default: Any = ...) -> Any:
        self.asked.append(name)
        if name not in self.data:
            if default is ...:
                raise self.error(name, "missing (required)")
            return default
        return self.data.pop(name)

    def _given(self, name: str, default: Any) -> tuple[bool, Any]:
        """``(True, value)`` when the key is present (popped), ``(False, default)`` else."""
        self.asked.append(name)
        if name in self.data:
            return True, self.data.pop(name)
        if default is ...:
            raise self.error(name, "missing (required)")
        return False, default

    def item(self, name: str, index: int, data: Any) -> Table:
        """Entry ``index`` (its ``data``) of the array of tables ``name`` of this table."""
        return Table(self.source, self.key(f"{name}[{index}]"), data)

    def sub(self, name: str, default: Any = ...) -> Table:
        """The sub-table ``name`` (``default``, a dict, when absent)."""
        return Table(self.source, self.key(name), self.raw(name, default))

    def string(self, name: str, default: Any = ..., choices: Sequence[str] | None = None):
        given, value = self._given(name, default)
        if not given:
            return value
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(name, f"must be one of {list(choices)}, got {value!r}")
        return value

    def boolean(self, name: str, default: Any = ...):
        given, value = self._given(name, default)
        if given and not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {value!r}")
        return value

    def number(self, name: str, default: Any = ..., *, low: float | None = None,
               low_open: bool = False, high: float | None = None, unit: str = ""):
        given, value = self._given(name, default)
        if not given:
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"must be a number{_unit(unit)}, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise self.error(name, f"must be finite, got {value!r}")
        if low is not None and (x < low or (low_open and x == low)):
            raise self.error(name, f"must be {'>' if low_open else '>='} {low}{_unit(unit)}, "
                                   f"got {value!r}")
        if high is not None and x > high:
            raise self.error(name, f"must be <= {high}{_unit(unit)}, got {value!r}")
        return x

    def integer(self, name: str, default: Any = ..., *, low: int = 0):
        given, value = self._given(name, default)
        if not given:
            return value
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {value!r}")
        if value < low:
            raise self.error(name, f"must be >= {low}, got {value!r}")
        return value

    def optional_vector(self, name: str, size: int | None = None, *, nonzero: bool = False,
                        unit: str = "") -> np.ndarray | None:
        """:meth:`vector`, or ``None`` when the key is absent."""
        if not self.has(name):
            return None
        return self.vector(name, size, nonzero=nonzero, unit=unit)

    def vector(self, name: str, size: int | None = None, default: Any = ..., *,
               nonzero: bool = False, unit: str = "") -> np.ndarray:
        given, value = self._given(name, default)
        if not given:
            return np.asarray(value, dtype=float)
        arr = _numbers(value)
        if arr is None or arr.ndim != 1:
            raise self.error(name, f"must be a list of numbers{_unit(unit)}, got {value!r}")
        if size is not None and arr.shape != (size,):
            raise self.error(name, f"must have {size} entries, got {len(arr)}")
        if not np.all(np.isfinite(arr)):
            raise self.error(name, f"must be finite, got {value!r}")
        if nonzero and not np.linalg.norm(arr) > 0:
            raise self.error(name, "must be a non-zero vector")
        return arr

    def matrix(self, name: str, columns: int, default: Any = ...) -> np.ndarray:
        given, value = self._given(name, default)
        if not given:
            return np.asarray(value, dtype=float)
        arr = _numbers(value)
        if arr is None or arr.ndim != 2 or arr.shape[1] != columns or arr.shape[0] < 1:
            raise self.error(name, f"must be a non-empty list of {columns}-vectors, got "
                                   f"{value!r}")
        if not np.all(np.isfinite(arr)):
            raise self.error(name, "must be finite")
        return arr

    def done(self) -> None:
        """Refuse the keys nobody asked for, naming the allowed ones and a close match."""
        if self.data:
            key = sorted(self.data)[0]
            allowed = sorted(set(self.asked))
            raise self.error(key, f"unknown key (allowed in "
                                  f"{'[' + self.path + ']' if self.path else 'the file'}: "
                                  f"{', '.join(allowed)}){close_match(key, allowed)}")


def _unit(unit: str) -> str:
    return f" ({unit})" if unit else ""


def _numbers(value) -> np.ndarray | None:
    def ok(v):
        if isinstance(v, list):
            return all(ok(x) for x in v)
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if not isinstance(value, list) or not ok(value):
        return None
    try:
        return np.array(value, dtype=float)
    except ValueError:  # ragged
        return None


def list_of_tables(top: Table, name: str, default) -> list:
    """The array of tables ``[[name]]`` of ``top`` (``default`` when absent)."""
    value = top.raw(name, default)
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise top.error(name, f"must be an array of tables ([[{name}]]), got {value!r}")
    return value
