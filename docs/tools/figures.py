"""Regenerate the figures of the docs' scenarios and maps pages: ``docs/figures/<name>.png``.

Usage (from the repository root, in the project's environment)::

    python docs/tools/figures.py [NAME ...]      # default: every name in SCENARIOS and MAPS

Each figure is what the command of :func:`command` writes: ``ctrqp compare
tasks/<name>.toml --plot docs/figures/<name>.png`` (every controller the task file lists,
from the same start) or ``ctrqp map tasks/<name>.toml --plot ...``, then resampled from
the command's 120 dpi to :data:`DPI` and stored with a 256-colour palette to keep the
repository small. The page shows the command next to the figure.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ("square", "obstacle", "load", "stability")
"""The shipped task files shown on the scenarios page, in its order."""

MAPS = ("workspace",)
"""The shipped map specs shown on the maps page (``ctrqp map``)."""

WRITTEN_DPI = 120
"""The resolution ``ctrqp compare --plot`` writes (:func:`ctrqp.plotting.save_figure`)."""

DPI = 90
"""The resolution of the stored figures."""


def shrink(path: Path) -> None:
    """Resample ``path`` from :data:`WRITTEN_DPI` to :data:`DPI`, 256 colours."""
    from PIL import Image

    with Image.open(path) as image:
        size = (round(image.width * DPI / WRITTEN_DPI), round(image.height * DPI / WRITTEN_DPI))
        small = image.convert("RGB").resize(size, Image.Resampling.LANCZOS)
    small.quantize(256, dither=Image.Dither.NONE).save(path, optimize=True, dpi=(DPI, DPI))


def command(name: str) -> list[str]:
    """The command line that writes the figure of ``tasks/<name>.toml`` (``ctrqp map`` for a
    map spec of :data:`MAPS`, ``ctrqp compare`` for a scenario)."""
    verb = "map" if name in MAPS else "compare"
    return ["ctrqp", verb, f"tasks/{name}.toml", "--plot", f"docs/figures/{name}.png"]


def main(argv: list[str] | None = None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or [*SCENARIOS, *MAPS]
    for name in names:
        cmd = command(name)
        print("$", " ".join(cmd), file=sys.stderr)
        subprocess.run([*cmd, "--quiet"], cwd=ROOT, check=True)
        shrink(ROOT / cmd[cmd.index("--plot") + 1])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
