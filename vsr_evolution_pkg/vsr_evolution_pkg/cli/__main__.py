"""``python -m vsr_evolution_pkg.cli`` runs the ``vsr`` command."""

import sys

from vsr_evolution_pkg.cli import console_main

if __name__ == "__main__":
    sys.exit(console_main())
