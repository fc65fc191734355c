"""The task-file schema, read off the parser itself (for the task-file reference).

:func:`task_file_schema` runs :func:`~ctrqp.scenario.parse.read_scenario` on *probe* tables:
:class:`~ctrqp.scenario.table.Table` objects that hold no data, answer every request of the
parser with the default or a sample value, and record what was asked for -- the key, its
kind (string, number, vector, ...), default, choices, unit and bounds. The choices of the
keys that select a variant (``type = "square" | "line" | ...``, ``preset``) and the presence
of optional keys are explored one table at a time, so each key is found together with the
variants that read it. A table counts only in the runs where the parser reached its
``done()`` (its list of allowed keys): the schema is exactly what the parser enforces, and
nothing in it is written by hand. :func:`entry_options` gives the keyword options of a
``[[tasks]]`` or ``[[controllers]]`` entry, from the constructor's annotations.
"""

from __future__ import annotations

import inspect
import itertools
import re
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ctrqp.errors import CtrqpError
from ctrqp.scenario.options import allowed_options, describe, option_hints
from ctrqp.scenario.parse import CONTROLLER_RESERVED, read_scenario, task_reserved
from ctrqp.scenario.table import Table
from ctrqp.solvers import SOLVERS
from ctrqp.tasks import task_types

__all__ = ["Key", "Option", "TableSchema", "entry_options", "task_file_schema"]

_SAMPLES = (np.array([0.01, -0.01, 0.0]), np.array([0.01, 0.01, 0.01]))
"""Sample 3-vectors a probe hands out in turn: perpendicular, the second with positive
entries (an edge length), both small (within reach, off the backbone)."""

_ABSENT = "(absent)"


@dataclass
class Key:
    """One key of a table: ``kind`` (``string``, ``number``, ``integer``, ``boolean``,
    ``vector``, ``matrix``, ``table``, ``tables`` or ``value``), whether it is required, its
    default and the constraints the parser checks; ``condition`` says when it is read
    (``""``: always; else e.g. ``type = "square"`` or ``q is absent``)."""

    name: str
    kind: str
    required: bool
    default: Any = None
    choices: tuple[str, ...] | None = None
    unit: str = ""
    low: float | None = None
    low_open: bool = False
    high: float | None = None
    size: int | None = None
    nonzero: bool = False
    condition: str = ""

    @property
    def type_words(self) -> str:
        """What the key takes, in words."""
        unit = f" ({self.unit})" if self.unit else ""
        if self.kind == "string":
            return ("one of " + ", ".join(f'"{c}"' for c in self.choices) if self.choices
                    else "a string")
        if self.kind in ("number", "integer"):
            bound = f" {'>' if self.low_open else '>='} {self.low:g}" if self.low is not None \
                else ""
            bound += f", <= {self.high:g}" if self.high is not None else ""
            return f"{'a number' if self.kind == 'number' else 'an integer'}{bound}{unit}"
        if self.kind == "vector":
            size = f"{self.size} " if self.size else ""
            return f"a list of {size}numbers{unit}" + (", not all zero" if self.nonzero else "")
        return {"boolean": "true or false", "matrix": f"a list of {self.size}-vectors{unit}",
                "table": "a table", "tables": "an array of tables"}.get(self.kind, "a value")


@dataclass
class TableSchema:
    """A table of the task file: ``path`` as in error messages without indices (``""`` for
    the file itself, ``"obstacles"`` for ``[[obstacles]]``), ``array`` for arrays of
    tables, and its keys in the order the parser reads them."""

    path: str
    array: bool
    keys: list[Key] = field(default_factory=list)

    def key(self, name: str) -> Key:
        return next(k for k in self.keys if k.name == name)


@dataclass
class Option:
    """A keyword option of a task or controller entry: its type in words and its default."""

    name: str
    type_words: str
    default: Any = None
    required: bool = False


def _plain(path: str) -> str:
    return re.sub(r"\[\d+\]", "", path)


class _Record:
    """What the parser asked of one probe table in one run."""

    def __init__(self, array: bool):
        self.array = array
        self.keys: dict[str, Key] = {}
        self.asked: set[str] = set()
        self.selectors: dict[str, tuple] = {}
        self.values: dict[str, Any] = {}
        self.done = False


class _Probe(Table):
    """A table without data: every request is recorded and answered with the default, the
    run's override or a sample value."""

    def __init__(self, path: str, run: _Run, array: bool = False):
        super().__init__("<schema>", path, {})
        self.run = run
        self.plain = _plain(path)
        self.record = run.records.setdefault(self.plain, _Record(array))
        self.samples = 0

    # -- recording
    def _chosen(self, name: str, values: tuple, baseline):
        self.record.selectors[name] = values
        value = self.run.overrides.get((self.plain, name), baseline)
        self.record.values[name] = value
        return value

    def _key(self, name: str, kind: str, default: Any, **spec) -> None:
        self.record.asked.add(name)
        self.record.keys.setdefault(name, Key(name, kind, default is ..., None if default is ...
                                              else default, **spec))

    # -- the Table interface
    def has(self, name: str) -> bool:
        self.record.asked.add(name)
        return bool(self._chosen(name, (False, True), False))

    def raw(self, name: str, default: Any = ...) -> Any:
        self._key(name, "value", default)
        if default is ... or self._chosen(name, (False, True), False):
            return [{}]  # given: one entry (of an array of tables, the only raw values read)
        return default

    def item(self, name: str, index: int, data: Any) -> Table:
        self.record.keys[name].kind = "tables"
        if data:  # a default entry: read for real
            return Table(self.source, self.key(f"{name}[{index}]"), data)
        return _Probe(self.key(f"{name}[{index}]"), self.run, array=True)

    def sub(self, name: str, default: Any = ...) -> Table:
        self._key(name, "table", default)
        return _Probe(self.key(name), self.run)

    def string(self, name: str, default: Any = ..., choices=None):
        same = [k for k, v in self.record.values.items()  # a default copied from a key
                if isinstance(default, str) and v == default and k != name]
        self._key(name, "string", f"same as {same[0]}" if same else default,
                  choices=None if choices is None else tuple(choices))
        if choices is not None and default not in choices:  # selects a variant
            values = tuple(choices) + (() if default is ... else (default,))
            return self._chosen(name, values, choices[0])
        if default is not ...:
            return default
        self.record.values[name] = self.run.sample(self.plain, name)
        return self.record.values[name]

    def boolean(self, name: str, default: Any = ...):
        self._key(name, "boolean", default)
        return False if default is ... else default

    def number(self, name: str, default: Any = ..., *, low=None, low_open=False, high=None,
               unit=""):
        self._key(name, "number", default, low=low, low_open=low_open, high=high, unit=unit)
        return (low or 0.0) + 0.01 if default is ... else default

    def integer(self, name: str, default: Any = ..., *, low: int = 0):
        self._key(name, "integer", default, low=low)
        return max(low, 1) if default is ... else default

    def optional_vector(self, name: str, size=None, *, nonzero=False, unit=""):
        self._key(name, "vector", None, size=size, nonzero=nonzero, unit=unit)
        return None

    def vector(self, name: str, size=None, default: Any = ..., *, nonzero=False, unit=""):
        self._key(name, "vector", default if default is ... else None, size=size,
                  nonzero=nonzero, unit=unit)
        if default is not ...:
            return np.asarray(default, dtype=float)
        self.samples += 1
        return _SAMPLES[(self.samples - 1) % 2] if size == 3 else np.full(size or 1, 0.05)

    def matrix(self, name: str, columns: int, default: Any = ...):
        self._key(name, "matrix", default if default is ... else None, size=columns)
        return np.asarray(_SAMPLES if default is ... else default, dtype=float)

    def done(self) -> None:
        self.record.done = True


class _Run:
    """One probe run of the parser, with ``overrides`` of the variant keys."""

    def __init__(self, overrides: dict[tuple[str, str], Any]):
        self.overrides = overrides
        self.records: dict[str, _Record] = {}
        with warnings.catch_warnings():  # the sample robot's warnings are nobody's business
            warnings.simplefilter("ignore")
            try:
                read_scenario(_Probe("", self), "<the file's name>")
            except (CtrqpError, ValueError):  # sample values rejected after reading
                pass

    @staticmethod
    def sample(path: str, name: str) -> str:
        """A valid value of a required free string (the type of an entry)."""
        if (path, name) == ("controllers", "type"):
            return next(iter(SOLVERS))
        if (path, name) == ("tasks", "type"):
            return next(n for n, c in task_types().items() if c.tracks_trajectory)
        return "probe"


def _explore() -> dict[str, list[tuple[dict, _Record]]]:
    """Run the parser on probes: the baseline, then for each table every combination of its
    variant keys (with the overrides under which the table was first reached)."""
    runs = [_Run({})]
    reached: dict[str, dict] = {p: {} for p in runs[0].records}
    seen: set[tuple] = {()}
    queue = list(runs[0].records)
    while queue:
        path = queue.pop(0)
        base = reached[path]
        record = next(r.records[path] for r in runs if path in r.records)
        names = sorted(record.selectors)
        for combo in itertools.product(*(record.selectors[n] for n in names)):
            overrides = {**base, **{(path, n): v for n, v in zip(names, combo, strict=True)}}
            token = tuple(sorted(overrides.items(), key=repr))
            if token in seen:
                continue
            seen.add(token)
            run = _Run(overrides)
            runs.append(run)
            for p in run.records:
                if p not in reached:
                    reached[p] = overrides
                    queue.append(p)
    out: dict[str, list[tuple[dict, _Record]]] = {}
    for run in runs:
        for p, rec in run.records.items():
            values = {n: v for (q, n), v in run.overrides.items() if q == p}
            out.setdefault(p, []).append(({**values, **rec.values}, rec))
    return out


def _condition(name: str, kind: str, runs: list[tuple[dict, _Record]]) -> tuple[bool, str]:
    """``(optional, when)``: whether ``name`` may be left out, and when the parser reads it
    (as ``kind``; ``""``: any) in terms of up to three variant keys of its table (``""``:
    always)."""
    read = [name in r.keys and kind in ("", r.keys[name].kind) for _, r in runs]
    if all(read):
        return False, ""
    selectors = sorted({s for values, _ in runs for s in values})
    for size in (1, 2, 3):
        for group in itertools.combinations(selectors, size):
            def at(values, group=group):
                return tuple(values.get(s, _ABSENT) for s in group)
            ok = {at(v) for (v, _), hit in zip(runs, read, strict=True) if hit}
            if all((at(v) in ok) == hit for (v, _), hit in zip(runs, read, strict=True)):
                return _words(name, group, ok, runs)
    return False, "in some variants"


def _words(name: str, group: tuple[str, ...], ok: set[tuple], runs) -> tuple[bool, str]:
    optional, parts = False, []
    for k, s in enumerate(group):
        values = sorted({t[k] for t in ok}, key=repr)
        everything = sorted({v.get(s, _ABSENT) for v, _ in runs}, key=repr)
        if values == everything:
            continue
        if s == name and values == [True]:
            optional = True
        elif {type(v) for v in everything} == {bool}:
            parts.append(f"{s} is {'given' if values == [True] else 'absent'}")
        else:
            parts.append(f"{s} = " + " or ".join(
                f'"{v}"' if isinstance(v, str) else repr(v) for v in values))
    return optional, " and ".join(parts)


def task_file_schema() -> list[TableSchema]:
    """Every table of the task file with the keys the parser reads there, in reading order
    (the file itself first)."""
    out = []
    for path, runs in _explore().items():
        names: dict[tuple[str, str], Key] = {}
        for _, rec in runs:  # every run: ``item`` tells arrays of tables
            for name, key in rec.keys.items():
                names.setdefault((name, "" if key.kind in ("value", "tables") else key.kind),
                                 key)
                if key.kind == "tables":
                    names[name, ""] = key
        complete = [(v, r) for v, r in runs if r.done]
        if not complete:
            raise RuntimeError(f"schema: the parser never completed the table {path!r} on "
                               "probes; adjust the probe's samples in ctrqp.scenario.schema")
        table = TableSchema(path, runs[0][1].array)
        for (name, kind), key in names.items():
            optional, key.condition = _condition(name, kind, complete)
            key.required = key.required and not optional
            table.keys.append(key)
        out.append(table)
    top = [k.name for k in next(t for t in out if t.path == "").keys]
    return sorted(out, key=lambda t: (t.path != "", top.index(t.path.split(".")[0])
                                      if t.path else 0, t.path))


def entry_options(cls, entry: str) -> list[Option]:
    """The keyword options of a ``[[tasks]]`` (``entry = "tasks"``) or ``[[controllers]]``
    entry of class ``cls``: the constructor's parameters the file may set."""
    reserved = task_reserved(cls) if entry == "tasks" else set(CONTROLLER_RESERVED)
    params = inspect.signature(cls.__init__).parameters
    hints = option_hints(cls)
    out = []
    for name in allowed_options(cls, reserved):
        default = params[name].default
        hint = hints.get(name, Any)
        words = describe(hint)
        required = default is inspect.Parameter.empty
        out.append(Option(name, words, None if required else default, required))
    return out
