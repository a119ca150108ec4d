"""``python -m recgen`` runs the CLI."""

import sys

from recgen.cli import main

sys.exit(main())
