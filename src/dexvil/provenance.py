"""What a reviewer needs to rerun a result: the source's commit and the command."""

from __future__ import annotations

import subprocess
from pathlib import Path

import dexvil


def source_commit() -> dict[str, object]:
    """The git commit of the dexvil source that runs now, and whether its tree had uncommitted changes
    (`{"commit": None}` when dexvil is not run from a git checkout, e.g. an installed wheel)."""
    source = Path(dexvil.__file__).resolve().parent

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", "-C", str(source), *args], capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "version": dexvil.__version__}
    return {"commit": commit, "dirty": bool(git("status", "--porcelain", "--", str(source)))}
