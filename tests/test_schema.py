"""The task-file schema read off the parser (ctrqp.scenario.schema) against the parser itself:
every key of the shipped task files is in it, each table's variant lists exactly the keys
the parser's own "unknown key" message allows, and a key the parser rejects is not in it."""

from __future__ import annotations

import copy
import re
import tomllib
from pathlib import Path

import pytest

from ctrqp.errors import ScenarioError
from ctrqp.scenario import parse_scenario
from ctrqp.scenario.schema import TableSchema, entry_options, task_file_schema
from ctrqp.solvers import SOLVERS, parse_spec
from ctrqp.tasks import task_types

TASKS = [p for p in sorted((Path(__file__).resolve().parents[1] / "tasks").glob("*.toml"))
         if "start" in tomllib.loads(p.read_text())]  # not the map specs (ctrqp map)
UNKNOWN = "zzz_not_a_key"


@pytest.fixture(scope="module")
def schema() -> dict[str, TableSchema]:
    return {t.path: t for t in task_file_schema()}


def load(path: Path) -> dict:
    return tomllib.loads(path.read_text())


def tables(data: dict, path: str = ""):
    """``(schema path, table)`` of every table in a parsed task file."""
    yield path, data
    for key, value in data.items():
        sub = f"{path}.{key}" if path else key
        if isinstance(value, dict):
            yield from tables(value, sub)
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for v in value:
                yield from tables(v, sub)


def holds(condition: str, table: dict) -> bool:
    """Whether a key's condition (``type = "square" and q is absent``) holds for ``table``."""
    for part in filter(None, condition.split(" and ")):
        if m := re.fullmatch(r"(\w+) is (given|absent)", part):
            if (m[1] in table) != (m[2] == "given"):
                return False
        elif m := re.fullmatch(r"(\w+) = (.+)", part):
            values = [v.strip('"') for v in m[2].split(" or ")]
            if str(table.get(m[1])) not in values:
                return False
        else:
            raise AssertionError(f"unreadable condition {condition!r}")
    return True


def allowed_keys(data: dict, where: list) -> list[str]:
    """The keys the parser's error names as allowed after adding an unknown key at ``where``."""
    data = copy.deepcopy(data)
    table = data
    for part in where:
        table = table[part]
    table[UNKNOWN] = 1
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, source="f")
    m = re.search(r"\(allowed[^:]*: ([^)]*)\)", str(err.value))
    assert m, str(err.value)
    assert UNKNOWN in str(err.value)
    return m[1].split(", ")


def test_every_table_is_found(schema):
    assert set(schema) == {"", "robot", "robot.tubes", "start", "load", "trajectory",
                           "obstacles", "metrics", "controllers", "tasks"}
    assert schema["obstacles"].array and schema["robot.tubes"].array
    assert not schema["trajectory"].array


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.stem)
def test_every_key_of_the_shipped_files_is_in_the_schema(schema, path):
    data = load(path)
    for where, table in tables(data):
        keys = {k.name for k in schema[where].keys}
        if where in ("tasks", "controllers"):
            cls = (task_types()[table["type"]] if where == "tasks"
                   else SOLVERS[parse_spec(table["type"])[0]])
            keys |= {o.name for o in entry_options(cls, where)}
        assert set(table) <= keys, (path.name, where, set(table) - keys)


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.stem)
def test_variants_list_what_the_parser_allows(schema, path):
    data = load(path)
    for name in ("", "robot", "start", "load", "trajectory", "metrics"):
        if name and name not in data:
            continue
        table = data[name] if name else data
        allowed = set(allowed_keys(data, [name] if name else []))
        every = {k.name for k in schema[name].keys}
        variant = {k.name for k in schema[name].keys if holds(k.condition, table)}
        assert variant <= allowed <= every, (path.name, name)
        if name in ("", "trajectory", "metrics", "load"):
            assert variant == allowed, (path.name, name)
    for i, obstacle in enumerate(data.get("obstacles", [])):
        allowed = set(allowed_keys(data, ["obstacles", i]))
        variant = {k.name for k in schema["obstacles"].keys if holds(k.condition, obstacle)}
        assert variant == allowed, (path.name, i)


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.stem)
def test_entry_options_are_what_the_parser_allows(path):
    data = load(path)
    for entry, registry in (("tasks", task_types()), ("controllers", None)):
        for i, item in enumerate(data.get(entry, [])):
            cls = (registry[item["type"]] if registry is not None
                   else SOLVERS[parse_spec(item["type"])[0]])
            options = {o.name for o in entry_options(cls, entry)}
            assert set(allowed_keys(data, [entry, i])) == options, (path.name, entry, i)


def test_a_rejected_key_is_not_in_the_schema(schema):
    data = load(TASKS[0])
    allowed_keys(data, ["trajectory"])  # the parser rejects it ...
    assert all(UNKNOWN not in {k.name for k in t.keys} for t in schema.values())  # ... here


def test_types_defaults_and_conditions(schema):
    traj = schema["trajectory"]
    assert traj.key("type").required and traj.key("type").choices == (
        "square", "polyline", "line", "circle", "points")
    assert traj.key("axis").condition == 'type = "circle"' and traj.key("axis").required
    assert traj.key("repeat").default == 1 and traj.key("repeat").condition == ""
    assert traj.key("side").condition == 'type = "square"'
    assert traj.key("side").type_words == "a number > 0 (m)"
    assert traj.key("origin").default == "world" and not traj.key("origin").required
    points = [k for k in traj.keys if k.name == "points"]  # one key, two kinds
    assert {k.kind for k in points} == {"integer", "matrix"}
    start = schema["start"]
    assert start.key("alpha").condition == "alpha_deg is absent and q is absent"
    assert not start.key("q").required and start.key("q").condition == ""
    assert schema["controllers"].key("name").default == "same as type"
    assert schema["robot.tubes"].key("gamma_min").required is False
    assert schema["robot.tubes"].key("inner_diameter").required is True
