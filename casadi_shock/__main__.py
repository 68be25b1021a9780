"""``python -m casadi_shock``: the ``casadi-shock`` command."""

import sys

from casadi_shock.cli import main

sys.exit(main())
