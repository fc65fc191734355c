"""Write ``docs/equations.csv``: each equation label of the paper's LaTeX source with its
published equation number and the section it is in.

Usage::

    python docs/tools/equation_table.py PAPER.tex [-o docs/equations.csv]

The numbering follows LaTeX with amsmath in the IEEEtran journal class: one counter for the
whole paper; ``equation``, ``multline`` and each row of ``align``, ``gather``, ``flalign``,
``alignat`` and ``eqnarray`` take the next number unless the row has ``\\nonumber`` or
``\\notag`` (``\\tag{x}`` prints ``x`` instead); starred environments and empty rows take
none; a ``subequations`` block takes one number ``N`` and its equations are ``Na``,
``Nb``, ... (a label of the block itself refers to ``N``). Sections are numbered I, II, ...
and subsections II-A, II-B, ... (IEEEtran). Comments (``%`` to the end of the line) and
``comment`` environments are skipped.
"""

from __future__ import annotations

import argparse
import csv
import re
import string
import sys
from pathlib import Path

NUMBERED_ROWS = {"align", "gather", "flalign", "alignat", "eqnarray"}
"""Environments whose rows are numbered one by one."""

NUMBERED_SINGLE = {"equation", "multline"}
"""Environments numbered once."""

TOKEN = re.compile(r"\\(?P<cmd>begin|end)\{(?P<env>[A-Za-z*]+)\}"
                   r"|\\label\{(?P<label>[^}]*)\}"
                   r"|\\(?P<flag>nonumber|notag)\b"
                   r"|\\tag\*?\{(?P<tag>[^}]*)\}"
                   r"|\\(?P<level>section|subsection|subsubsection)(?P<star>\*?)\s*\{"
                   r"|(?P<row>\\\\)")

FIELDS = ("label", "equation", "section", "section_title", "subsection_title")


def roman(n: int) -> str:
    out = ""
    for value, digits in ((1000, "M"), (900, "CM"), (500, "D"), (400, "CD"), (100, "C"),
                          (90, "XC"), (50, "L"), (40, "XL"), (10, "X"), (9, "IX"), (5, "V"),
                          (4, "IV"), (1, "I")):
        while n >= value:
            out, n = out + digits, n - value
    return out


def strip_comments(tex: str) -> str:
    """The source without ``%`` comments and ``comment`` environments."""
    tex = re.sub(r"(?<!\\)%.*", "", tex)
    return re.sub(r"\\begin\{comment\}.*?\\end\{comment\}", "", tex, flags=re.S)


def braced(tex: str, start: int) -> tuple[str, int]:
    """The text up to the brace closing the one opened just before ``start``."""
    depth, k = 1, start
    while depth:
        depth += {"{": 1, "}": -1}.get(tex[k], 0)
        k += 1
    return " ".join(tex[start:k - 1].split()), k


class Numbering:
    """The equation and section counters while walking the source."""

    def __init__(self) -> None:
        self.counter = 0
        self.sub: list[int] | None = None  # [number of the block, equations in it]
        self.sections = [0, 0]
        self.titles = ["", ""]
        self.rows: list[dict] = []  # the open rows, innermost last
        self.labels: dict[str, dict] = {}

    def section(self, level: str, title: str) -> None:
        if level == "section":
            self.sections, self.titles = [self.sections[0] + 1, 0], [title, ""]
        elif level == "subsection":
            self.sections[1] += 1
            self.titles[1] = title

    def where(self) -> dict:
        sec = roman(self.sections[0]) + (f"-{string.ascii_uppercase[self.sections[1] - 1]}"
                                         if self.sections[1] else "")
        return {"section": sec, "section_title": self.titles[0],
                "subsection_title": self.titles[1]}

    def next_number(self) -> str:
        if self.sub is not None:
            self.sub[1] += 1
            return f"{self.sub[0]}{string.ascii_lowercase[self.sub[1] - 1]}"
        self.counter += 1
        return str(self.counter)

    def open_row(self) -> None:
        self.rows.append({"labels": [], "skip": False, "tag": None, "content": False})

    def close_row(self) -> None:
        row = self.rows.pop()
        if row["skip"] or not (row["content"] or row["labels"] or row["tag"]):
            number = None
        else:
            number = row["tag"] or self.next_number()
        for label in row["labels"]:
            if number is None:
                raise ValueError(f"label {label!r} is on an unnumbered row")
            self.labels[label] = {"label": label, "equation": number, **self.where()}

    def label(self, name: str) -> None:
        if self.rows:
            self.rows[-1]["labels"].append(name)
        elif self.sub is not None:
            self.labels[name] = {"label": name, "equation": str(self.sub[0]), **self.where()}


def number_equations(tex: str) -> list[dict]:
    """Rows ``{label, equation, section, section_title, subsection_title}`` in source order,
    for every label of a numbered equation."""
    tex = strip_comments(tex)
    state = Numbering()
    stack: list[str] = []
    pos = 0
    for m in TOKEN.finditer(tex):
        if m.start() < pos:
            continue
        if state.rows and tex[pos:m.start()].strip():
            state.rows[-1]["content"] = True
        pos = m.end()
        top = stack[-1] if stack else ""
        if m["level"]:
            title, pos = braced(tex, m.end())
            if not m["star"]:
                state.section(m["level"], title)
        elif m["cmd"] == "begin":
            stack.append(m["env"])
            if m["env"] == "subequations":
                state.counter += 1
                state.sub = [state.counter, 0]
            elif m["env"] in NUMBERED_ROWS | NUMBERED_SINGLE:
                state.open_row()
        elif m["cmd"] == "end":
            if m["env"] in NUMBERED_ROWS | NUMBERED_SINGLE:
                state.close_row()
            elif m["env"] == "subequations":
                state.sub = None
            stack.pop()
        elif m["label"] is not None:
            if top in NUMBERED_ROWS | NUMBERED_SINGLE or state.rows or top == "subequations":
                state.label(m["label"])
        elif m["flag"] and state.rows:
            state.rows[-1]["skip"] = True
        elif m["tag"] is not None and state.rows:
            state.rows[-1]["tag"] = m["tag"]
        elif m["row"] and top in NUMBERED_ROWS:
            state.close_row()
            state.open_row()
    return list(state.labels.values())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tex", type=Path, help="the paper's LaTeX source")
    ap.add_argument("-o", "--output", type=Path,
                    default=Path(__file__).resolve().parents[1] / "equations.csv")
    args = ap.parse_args(argv)
    rows = number_equations(args.tex.read_text(encoding="utf-8"))
    with args.output.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, FIELDS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    print(f"{args.output}: {len(rows)} equation labels", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
