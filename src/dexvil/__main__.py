"""`python -m dexvil` runs the CLI."""

import sys

from dexvil.cli import main

sys.exit(main())
