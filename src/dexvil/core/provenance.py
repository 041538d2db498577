"""What a reviewer needs to rerun a result: the source's commit and the command."""

from __future__ import annotations

import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path


def source_commit() -> dict[str, object]:
    """The git commit of the dexvil source that runs now, and whether its tree had uncommitted changes
    (`{"commit": None}` when dexvil is not run from a git checkout, e.g. an installed wheel)."""
    source = Path(__file__).resolve().parents[1]  # the dexvil package

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", "-C", str(source), *args], capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "version": _version()}
    return {"commit": commit, "dirty": bool(git("status", "--porcelain", "--", str(source)))}


def _version() -> str | None:
    try:
        return version("dexvil")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return None
