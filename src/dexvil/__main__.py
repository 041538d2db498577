"""`python -m dexvil` runs the CLI."""

import sys

from dexvil.cli.commands import main

sys.exit(main())
