"""Sphinx configuration of the ctrqp documentation.

Build (warnings are errors)::

    sphinx-build -W --keep-going -b html docs docs/_build/html
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))

import ctrqp  # noqa: E402

project = "ctrqp"
author = "ctrqp developers"
copyright = "ctrqp developers, BSD-3-Clause"
release = ctrqp.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax served with the pages, no network needed
    "sphinx.ext.viewcode",
    "myst_parser",
    "task_reference",
    "reexports",
    "equation_labels",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "tools", "_ext", "tutorial"]
templates_path: list[str] = []

default_role = "code"
nitpicky = False
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = True
autosummary_generate = False

try:
    import furo  # noqa: F401
    html_theme = "furo"
except ImportError:  # pragma: no cover - the docs extra installs furo
    html_theme = "alabaster"
html_title = f"ctrqp {release}"
html_static_path: list[str] = []

myst_heading_anchors = 3
