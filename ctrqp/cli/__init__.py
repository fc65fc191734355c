"""The ``ctrqp`` command line: ``info``, ``run``, ``compare``, ``bench``.

::

    ctrqp info [--preset paper|two_tube|four_tube] [--alpha-deg A ...] [--gamma G ...]
               [--force FX FY FZ]
    ctrqp run FILE [--controller NAME] [--rrd PATH] [--plot PATH] [--json PATH]
    ctrqp compare FILE [--controllers A,B,...] [--rrd PATH] [--plot PATH] [--json PATH]
    ctrqp bench fk|hessian|step|scenarios|endurance|qp [options]

Every command takes ``--quiet`` (no table, no progress) and ``--progress`` (progress bars
even when the output is not a terminal; by default they are shown on a terminal only).
Exit status: 0 on success, 1 when a run stopped early (its partial results are still
printed and written), 2 for a bad command line or task file -- reported, as every user
error, in one line ``ctrqp: error: ...`` before any work starts.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Sequence

from ctrqp.cli.common import UsageError, error
from ctrqp.cli.parser import build_parser
from ctrqp.errors import ConfigurationError, CtrqpError, CtrqpWarning, ScenarioError

__all__ = ["build_parser", "main"]


def _one_line_warnings(python_show):
    """A ``warnings.showwarning`` that prints ctrqp's own warnings as one line
    ``ctrqp: warning: ...`` and hands the others to ``python_show``."""

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        if issubclass(category, CtrqpWarning):
            print(f"ctrqp: warning: {' '.join(str(message).split())} ({category.__name__})",
                  file=sys.stderr if file is None else file)
        else:
            python_show(message, category, filename, lineno, file, line)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ctrqp`` console script; returns the exit status."""
    args = build_parser().parse_args(argv)
    with warnings.catch_warnings():
        warnings.showwarning = _one_line_warnings(warnings.showwarning)
        return _run(args)


def _run(args) -> int:
    try:
        return int(args.func(args) or 0)
    except (ScenarioError, ConfigurationError, UsageError) as exc:
        error(str(exc))
        return 2
    except CtrqpError as exc:
        error(f"{type(exc).__name__}: {exc}")
        return 1
    except KeyboardInterrupt:  # pragma: no cover - interactive
        error("interrupted")
        return 130


