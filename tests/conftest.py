"""Test set-up: experts come from ../shared/experts, the cache is per test session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED_EXPERTS = Path(__file__).resolve().parents[2] / "shared" / "experts"
# Before dexvil is imported anywhere: a mirror of the expert files, laid out like shared/experts/.
os.environ.setdefault("DEXVIL_EXPERTS_URL", str(SHARED_EXPERTS))

import dexvil  # noqa: E402  (chooses MUJOCO_GL before any test module imports mujoco)

assert dexvil.__version__


@pytest.fixture(scope="session")
def experts_dir() -> Path:
    path = Path(os.environ["DEXVIL_EXPERTS_URL"].removeprefix("file://"))
    if not (path / "hand_dapg").is_dir():
        pytest.fail(f"The expert files are not at {path}: set DEXVIL_EXPERTS_URL to a copy of shared/experts.")
    return path


@pytest.fixture(scope="session", autouse=True)
def session_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Every test session converts experts into its own fresh cache."""
    cache = tmp_path_factory.mktemp("dexvil-cache")
    os.environ["DEXVIL_CACHE_DIR"] = str(cache)
    return cache
