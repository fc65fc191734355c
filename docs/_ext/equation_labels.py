"""The ``equation-labels`` directive: the table of ``docs/equations.csv`` (written by
``docs/tools/equation_table.py`` from the paper's LaTeX source) as a list table, one row per
label with its published number and section."""

from __future__ import annotations

import csv
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective


class EquationLabels(SphinxDirective):
    required_arguments = 1  # the CSV file, relative to the page

    def run(self) -> list[nodes.Node]:
        path = Path(self.env.doc2path(self.env.docname)).parent / self.arguments[0]
        self.env.note_dependency(str(path))
        with path.open(encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
        lines = [".. list-table::", "   :header-rows: 1", "   :widths: 25 10 65", "",
                 "   * - Label", "     - Equation", "     - Section"]
        for row in rows:
            title = " / ".join(t for t in (row["section_title"], row["subsection_title"]) if t)
            lines += [f"   * - ``{row['label']}``", f"     - Eq. ({row['equation']})",
                      f"     - {row['section']} {title}"]
        container = nodes.container()
        self.state.nested_parse(StringList(lines, str(path)), self.content_offset, container)
        return container.children


def setup(app):
    app.add_directive("equation-labels", EquationLabels)
    return {"version": "1", "parallel_read_safe": True}
