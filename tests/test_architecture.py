"""The one-way architecture, checked on the source: layers, private names, sizes, registries.

Data flows one way: description -> mechanics -> derivatives -> robot / configuration ->
ellipsoids -> manipulability, weights, scene -> tasks -> solvers -> indices -> results ->
recorder -> control -> scenario -> blueprint -> logging / plotting -> batch -> bench -> cli. A
module may import only from its own package or from lower layers -- also inside functions.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "ctrqp"

LAYERS = [
    ["errors", "version", "kernel_cache"],
    ["joint_space"],
    ["description"],
    ["mechanics"],
    ["derivatives"],
    ["robot", "finite_difference"],
    ["configuration"],
    ["ellipsoids"],
    ["manipulability", "weights", "scene"],
    ["tasks"],
    ["solvers"],
    ["indices"],
    ["results"],
    ["recorder"],
    ["control"],
    ["simulation"],
    ["scenario"],
    ["blueprint"],
    ["logging", "plotting"],
    ["batch"],
    ["bench"],
    ["cli"],
    ["__main__"],
]
LEVEL = {name: k for k, group in enumerate(LAYERS) for name in group}

KERNELS = {"mechanics/core.py", "mechanics/jets.py", "mechanics/fused.py"}
"""The numba kernels, exempt from the size limits."""

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
LONG_MARK = "# long:"
"""A function longer than the limit carries this comment in its signature with a reason."""


def modules():
    return sorted(p for p in ROOT.rglob("*.py") if "__pycache__" not in p.parts)


def top(path: Path) -> str:
    rel = path.relative_to(ROOT)
    return rel.parts[0].removesuffix(".py") if rel.parts[0] != "__init__.py" else ""


def imported(tree: ast.AST, path: Path):
    """``(line, ctrqp top-level name)`` of every import of ctrqp in the module."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "ctrqp":
                    yield node.lineno, parts[1] if len(parts) > 1 else ""
        elif isinstance(node, ast.ImportFrom) and node.module:
            parts = node.module.split(".")
            if node.level or parts[0] != "ctrqp":
                continue
            if len(parts) > 1:
                yield node.lineno, parts[1]
            else:  # from ctrqp import x: a submodule, or the package itself
                for alias in node.names:
                    sub = ROOT / alias.name
                    known = sub.is_dir() or sub.with_suffix(".py").exists()
                    yield node.lineno, alias.name if known else ""


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_point_down(path):
    here = top(path)
    if here == "":
        return  # ctrqp/__init__.py re-exports the public API
    assert here in LEVEL, f"{here} is not in the layer map of this test"
    tree = ast.parse(path.read_text())
    for line, name in imported(tree, path):
        if name == here:
            continue
        assert name != "", f"{path.name}:{line} imports the ctrqp package top level"
        assert name in LEVEL, f"{path.name}:{line}: {name} is not in the layer map"
        assert LEVEL[name] < LEVEL[here], (
            f"{path.relative_to(ROOT)}:{line} imports ctrqp.{name}, a layer above (or beside) "
            f"ctrqp.{here}")


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_private_names_of_other_modules(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            for alias in node.names:
                assert not (alias.name.startswith("_") and not alias.name.startswith("__")), (
                    f"{path.name}:{node.lineno} imports the private {alias.name}")
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") \
                and not node.attr.startswith("__"):
            owner = node.value
            ok = isinstance(owner, ast.Name) and owner.id in ("self", "cls")
            assert ok, f"{path.name}:{node.lineno} reads the private attribute {node.attr}"


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_sizes(path):
    rel = str(path.relative_to(ROOT))
    if rel in KERNELS:
        return
    text = path.read_text()
    lines = text.splitlines()
    assert len(lines) <= MAX_MODULE_LINES, f"{rel} has {len(lines)} lines"
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            length = node.end_lineno - node.lineno + 1
            signature = "\n".join(lines[node.lineno - 1:node.body[0].lineno - 1])
            if length > MAX_FUNCTION_LINES:
                assert LONG_MARK in signature, (
                    f"{rel}:{node.lineno} {node.name} has {length} lines and no "
                    f"'{LONG_MARK} <reason>' on its def line")


def test_registries():
    from ctrqp.indices import INDICES
    from ctrqp.solvers import SOLVERS
    from ctrqp.tasks import Task, task_types

    assert {"rr", "dls", "tsgp", "qp"} <= set(SOLVERS)
    types = task_types()
    assert {"tip_position", "joint_limits", "manipulability", "obstacle_avoidance",
            "body_velocity", "velocity_limits"} <= set(types)
    assert all(issubclass(cls, Task) and cls.type_name == name for name, cls in types.items())
    assert {"vmi", "vmi_weighted", "oriented_vmi", "oriented_cmi"} <= set(INDICES)
