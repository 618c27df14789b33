"""``python -m lqrdob_casadi.cli``: the ``lqrdob`` command."""

import sys

from . import main

sys.exit(main())
