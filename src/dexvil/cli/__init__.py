"""The `dexvil` command: its table of subcommands (`commands`, whose `main` this exports), flags built from
dataclasses (`args`), `train`'s subcommand per algorithm (`train`) and every other command's options (`options`)."""

from dexvil.cli.commands import main

__all__ = ["main"]
