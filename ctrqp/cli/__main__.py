"""``python -m ctrqp.cli``: the same as ``python -m ctrqp``."""

import sys

from ctrqp.cli import main

sys.exit(main())
