"""The ``task-file-reference`` directive: the task-file reference, generated at build time
from the parser (:mod:`ctrqp.scenario.schema`), so it cannot drift from what the parser
accepts."""

from __future__ import annotations

import sys
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from task_reference_rst import reference_rst


class TaskFileReference(SphinxDirective):
    """Insert the generated reference (reStructuredText) here."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        lines = StringList(reference_rst().splitlines(), "<task-file-reference>")
        container = nodes.container()
        nested_parse_with_titles(self.state, lines, container)
        return container.children


def setup(app):
    app.add_directive("task-file-reference", TaskFileReference)
    return {"version": "1", "parallel_read_safe": True}
