"""``python -m uneven_planner`` runs the CLI."""

import sys

from uneven_planner.cli import main

sys.exit(main())
