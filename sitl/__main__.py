"""``python -m sitl`` runs the simulator (same as the ``usv-sitl`` console script)."""

import sys

from sitl.cli import main

sys.exit(main())
