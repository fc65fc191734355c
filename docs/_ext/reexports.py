"""Resolve cross-references to re-exported names (``ctrqp.scene.Cuboid``) to the object's
documented definition (``ctrqp.scene.solids.Cuboid``): the API pages document each object
once, where it is defined, while docstrings cite the public path."""

from __future__ import annotations

import importlib
from typing import Any

_MISSING = object()


def locate(path: str) -> Any:
    """The object named by the dotted ``path``, or ``_MISSING``."""
    parts = path.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        try:
            for name in parts[k:]:
                obj = getattr(obj, name)
        except AttributeError:
            return _MISSING
        return obj
    return _MISSING


def definition(env, target: str) -> str | None:
    """The documented name of the object ``target`` refers to, if it differs."""
    obj = locate(target)
    if obj is _MISSING:
        return None
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if isinstance(module, str) and isinstance(qualname, str):
        real = f"{module}.{qualname}"
        return real if real != target else None
    last = target.rsplit(".", 1)[-1]  # data: the documented name bound to the same object
    for name in env.get_domain("py").objects:
        if name != target and name.endswith("." + last) and locate(name) is obj:
            return name
    return None


def resolve(app, env, node, contnode):
    if node.get("refdomain") != "py" or not node.get("reftarget", "").startswith("ctrqp"):
        return None
    real = definition(env, node["reftarget"])
    if real is None:
        return None
    return env.get_domain("py").resolve_xref(env, node["refdoc"], app.builder,
                                              node["reftype"], real, node, contnode)


def setup(app):
    app.connect("missing-reference", resolve)
    return {"version": "1", "parallel_read_safe": True}
