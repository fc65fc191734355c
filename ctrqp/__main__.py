"""``python -m ctrqp``: the command line (:mod:`ctrqp.cli`)."""

import sys

from ctrqp.cli import main

sys.exit(main())
