"""What every command shares: one-line errors, quiet printing, progress decisions, the
checks of output paths before any work, the first-run notice of the numba compile."""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

import numpy as np

__all__ = ["UsageError", "announce_compile", "check_output", "error", "progress", "say",
           "warm_up"]

PLOT_FORMATS = ("png", "pdf", "svg", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp")
"""Figure formats ``--plot`` accepts (by the file suffix)."""


class UsageError(Exception):
    """A bad command line found after parsing (exit status 2)."""


def error(msg: str) -> None:
    """``ctrqp: error: <msg>`` on one line of stderr."""
    print(f"ctrqp: error: {' '.join(str(msg).split())}", file=sys.stderr)


def say(args, *parts) -> None:
    """Print unless ``--quiet``."""
    if not getattr(args, "quiet", False):
        print(*parts)


def progress(args) -> bool:
    """Whether to show progress bars: ``--progress``, or a terminal without ``--quiet``."""
    if getattr(args, "quiet", False):
        return False
    return bool(getattr(args, "progress", False)) or sys.stderr.isatty()


def check_output(path: str | None, flag: str, suffixes: tuple[str, ...] | None = None) -> None:
    """Refuse an output path whose format is unknown or whose folder cannot be written,
    before any work starts."""
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{flag} {path}: is a folder, give a file name")
    if suffixes is not None and p.suffix.lower().lstrip(".") not in suffixes:
        raise UsageError(f"{flag} {path}: unknown format {p.suffix or '(no suffix)'!r} "
                         f"(use one of {', '.join('.' + s for s in suffixes)})")
    folder = p.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise UsageError(f"{flag} {path}: {folder} is a file, not a folder")
    if not os.access(folder, os.W_OK):
        raise UsageError(f"{flag} {path}: cannot write into {folder}")


def _compiled() -> bool:
    """Whether numba's cache holds the compiled core (its index files exist)."""
    from ctrqp.mechanics import core

    cache = Path(core.__file__).parent / "__pycache__"
    return any(cache.glob("core.*.nbi"))


def announce_compile() -> None:
    """The one-line notice, on stderr, before the first run compiles the numerical core."""
    if not _compiled():
        print("ctrqp: compiling the numerical core once (2-4 min on 2 cores); later runs "
              "load it from numba's cache", file=sys.stderr)


def warm_up(scenario=None, controllers=None) -> None:
    """Load (or compile) the numerical core before a progress bar starts or anything is
    timed. Touches every kernel a closed loop uses: cold and warm-started (chord) solves,
    loaded and unloaded, J and C with and without the Hessians, at body points; with a
    ``scenario``, also the first two steps of each of its ``controllers`` (names; default:
    those the file lists), which load the solvers', the weights' and the indices' kernels."""
    from ctrqp.robot import paper_robot

    robot = paper_robot()
    q = robot.q_from([0.0, 2.0, -1.0], [0.06, 0.05, 0.04])
    wrench = [0.0, 0.0, -0.1, 0.0, 0.0, 0.0]
    shape = robot.solve(q, wrench)
    near = q + np.tile([0.01, -2e-4], robot.n)
    robot.solve(near, guess=robot.solve(q))  # unloaded: the reduced problem's warm start
    robot.kinematics(near, wrench, guess=shape)
    robot.kinematics(near, wrench, guess=shape, hessians=True, points=[0.05])
    if scenario is not None:
        _rehearse(scenario, controllers)


def _rehearse(scenario, controllers) -> None:
    """The first two steps of each of ``controllers`` on ``scenario`` (failures ignored: the
    run itself reports them)."""
    from dataclasses import replace

    from ctrqp.scene import Trajectory

    path = scenario.trajectory
    short = replace(scenario, trajectory=Trajectory(path.points[:2], (), path.name))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        short.compare(controllers)
