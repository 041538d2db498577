"""Every benchmark and script still runs against the package as it is: each answers `--help` (its imports and
module-level settings are executed), so a renamed option or module fails here, not in a reviewer's rerun."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SIDE_ENVIRONMENTS = {"check_lerobot.py", "check_robomimic.py"}
"""Scripts that import a peer library: they run in its side environment (scripts/side_venv.sh)."""
SCRIPTS = sorted(path for folder in ("benchmarks", "scripts") for path in (ROOT / folder).glob("*.py")
                 if path.name not in SIDE_ENVIRONMENTS)


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda path: f"{path.parent.name}/{path.name}")
def test_the_script_answers_help(script):
    done = subprocess.run([sys.executable, str(script), "--help"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
