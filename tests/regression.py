"""Recorded runs of the shipped task files, to check that refactors change no number.

``python tests/regression.py`` rewrites ``tests/data/regression.json`` from the current code
(do that only on purpose, when a change of a controller is meant to change the numbers);
:func:`capture` is what the test compares against it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "regression.json"
FIELDS = ("q", "tip", "position_error", "vmi_weighted", "oriented_vmi", "oriented_cmi",
          "obstacle_distance", "stability", "stability_index")
FILES = ("square", "obstacle", "load", "stability")


def capture(name: str, controller: str) -> dict:
    """The recorded arrays of one shipped file and controller (``None`` for NaN)."""
    from ctrqp.scenario import load_scenario

    scn = load_scenario(ROOT / "tasks" / f"{name}.toml")
    result = scn.run(scn.controller(controller), raise_on_failure=False)
    out: dict = {"steps": result.steps, "completed": result.completed}
    for key in FIELDS:
        arr = np.asarray(getattr(result, key), dtype=float)
        out[key] = np.where(np.isfinite(arr), arr, np.nan).tolist()
    return out


def controllers(name: str) -> list[str]:
    """The controllers the shipped file lists."""
    from ctrqp.scenario import load_scenario

    return [c.name for c in load_scenario(ROOT / "tasks" / f"{name}.toml").controllers]


def main() -> None:
    data = {name: {c: capture(name, c) for c in controllers(name)} for name in FILES}
    DATA.write_text(json.dumps(data))
    print(f"wrote {DATA}")


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main()
