"""The documentation's sources stay true to the code: the tutorial runs, every equation label
a docstring cites is in the equation table, the generated task-file reference names every
key the parser reads, every module has an API page, and the scenario figures and their
commands exist. (The Sphinx build itself runs in ``.ci/run``.)"""

from __future__ import annotations

import ast
import csv
import re
import runpy
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "tools"))

import equation_table  # noqa: E402
import figures  # noqa: E402
from task_reference_rst import DESCRIPTIONS, reference_rst  # noqa: E402

LABEL = r"(?!eqs?\.)[A-Za-z][A-Za-z0-9_]*"
CITATION = re.compile(rf"\beqs?\.\s+({LABEL}(?:\s*(?:,|\.\.|and)\s*{LABEL})*)")


def sources() -> list[Path]:
    """The files whose text cites equations: the package, examples, README and docs."""
    files = [*ROOT.joinpath("ctrqp").rglob("*.py"), *ROOT.joinpath("examples").glob("*.py"),
             ROOT / "README.md", *DOCS.glob("*.rst"), *DOCS.glob("*.md")]
    return sorted(f for f in files if "__pycache__" not in f.parts)


def table_labels() -> dict[str, dict]:
    with (DOCS / "equations.csv").open(encoding="utf-8") as f:
        return {row["label"]: row for row in csv.DictReader(f)}


def cited_labels(text: str) -> set[str]:
    """Labels after ``eq.`` / ``eqs.``: the first always, the others after ``..`` always and
    after ``,`` / ``and`` when they look like a label (an underscore or a capital)."""
    out = set()
    for m in CITATION.finditer(text):
        parts = re.split(r"\s*(,|\.\.|and)\s*", m[1])
        out.add(parts[0])
        for sep, word in zip(parts[1::2], parts[2::2], strict=True):
            if sep == ".." or "_" in word or word != word.lower():
                out.add(word)
    return out


def test_citations_are_found():
    text = "eqs. ode_kinematics ..\n    boundary_definition, eq. EV and DU, eq. CME_def and the"
    assert cited_labels(text) == {"ode_kinematics", "boundary_definition", "EV", "DU",
                                  "CME_def"}


def test_every_cited_equation_label_is_in_the_table():
    labels = table_labels()
    missing = {}
    for path in sources():
        bad = cited_labels(path.read_text(encoding="utf-8")) - set(labels)
        if bad:
            missing[str(path.relative_to(ROOT))] = sorted(bad)
    assert not missing, f"labels not in docs/equations.csv: {missing}"
    assert len(labels) > 30


def test_equation_table_rows():
    for row in table_labels().values():
        assert re.fullmatch(r"\d+[a-z]?", row["equation"]), row
        assert re.fullmatch(r"[IVXL]+(-[A-Z])?", row["section"]), row
        assert row["section_title"], row


def test_equation_numbering_conventions():
    tex = r"""
    \section{Intro}
    \begin{equation} a \label{one} \end{equation}
    \begin{equation*} b \end{equation*}
    % \begin{equation} \label{commented} \end{equation}
    \subsection{Model}
    \begin{subequations} \label{block}
    \begin{align}
      x &= 1 \label{block_a} \\
      y &= 2 \nonumber \\
      z &= \begin{bmatrix} 1 \\ 2 \end{bmatrix} \label{block_b} \\
    \end{align}
    \end{subequations}
    \begin{align}
      u &= 1 \label{row1} \\ v &= 2 \tag{T} \label{tagged} \\ w &= 3 \label{row2}
    \end{align}
    \section*{Unnumbered}
    \section{Method}
    \begin{equation} \begin{aligned} p &= 1 \\ q &= 2 \end{aligned} \label{multi} \end{equation}
    """
    rows = {r["label"]: r for r in equation_table.number_equations(tex)}
    assert {k: r["equation"] for k, r in rows.items()} == {
        "one": "1", "block": "2", "block_a": "2a", "block_b": "2b", "row1": "3",
        "tagged": "T", "row2": "4", "multi": "5"}
    assert rows["one"]["section"] == "I" and rows["block"]["section"] == "I-A"
    assert rows["block"]["subsection_title"] == "Model"
    assert rows["multi"]["section"] == "II" and rows["multi"]["section_title"] == "Method"


def test_tutorial_runs(capsys):
    runpy.run_path(str(DOCS / "tutorial" / "tutorial.py"), run_name="__main__")
    out = capsys.readouterr().out
    for step in ("tip at", "tsgp", "qp:", "by hand", "control_step", "simulate: 12 of 12"):
        assert step in out


def test_tutorial_page_includes_every_step():
    script = (DOCS / "tutorial" / "tutorial.py").read_text()
    page = (DOCS / "tutorial.rst").read_text()
    steps = re.findall(r"^# \[(\w+)\]$", script, flags=re.M)
    assert len(steps) >= 8
    for step in steps:
        assert f"# [/{step}]" in script
        assert f":start-after: # [{step}]" in page and f":end-before: # [/{step}]" in page


def test_task_reference_names_every_key():
    from ctrqp.scenario.schema import entry_options, task_file_schema
    from ctrqp.solvers import SOLVERS
    from ctrqp.tasks import task_types

    text = reference_rst()
    for table in task_file_schema():
        for key in table.keys:
            assert f"``{key.name}``" in text, (table.path, key.name)
    for entry, registry in (("tasks", task_types()), ("controllers", SOLVERS)):
        for name, cls in registry.items():
            assert f'``type = "{name}"``' in text
            for option in entry_options(cls, entry):
                assert f"``{option.name}``" in text
    assert "zzz" not in text and len(DESCRIPTIONS) > 50


def test_api_pages_cover_every_module():
    documented = set()
    for page in (DOCS / "api").glob("*.rst"):
        documented |= set(re.findall(r"^\.\. automodule:: (\S+)$", page.read_text(), re.M))
    modules = set()
    for path in ROOT.joinpath("ctrqp").rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if "__pycache__" in parts or parts[-1] == "__main__":
            continue
        modules.add(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    assert modules - documented == set()
    assert documented - modules == set()


@pytest.mark.parametrize("name", [*figures.SCENARIOS, *figures.MAPS])
def test_scenario_figures_and_commands(name):
    cmd = figures.command(name)
    assert (ROOT / cmd[2]).exists() and (ROOT / cmd[-1]).exists()
    assert (ROOT / cmd[-1]).stat().st_size < 400_000
    page = (DOCS / ("maps.rst" if name in figures.MAPS else "scenarios.rst")).read_text()
    assert " ".join(cmd) in page and f".. image:: figures/{name}.png" in page


def test_no_references_outside_the_project():
    outside = [".." + "/shared", "DESIGN" + ".md", "/" + "work/"]
    files = [*sources(), *DOCS.rglob("*.py"), *ROOT.joinpath("tests").glob("*.py")]
    for path in files:
        text = path.read_text(encoding="utf-8")
        for bad in outside:
            assert bad not in text, (str(path.relative_to(ROOT)), bad)


def test_docs_tools_are_valid_python():
    for path in [*DOCS.joinpath("tools").glob("*.py"), *DOCS.joinpath("_ext").glob("*.py"),
                 DOCS / "conf.py"]:
        ast.parse(path.read_text(), str(path))
