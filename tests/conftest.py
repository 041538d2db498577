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


@pytest.fixture(scope="session")
def door_dataset(tmp_path_factory, session_cache) -> Path:
    """3 door expert episodes at 32×32 from two cameras, collected by 2 workers (read-only for tests)."""
    from dexvil.collect import CollectConfig, collect

    path = tmp_path_factory.mktemp("data") / "door.hdf5"
    report = collect(
        CollectConfig(task="door", episodes=3, out=path, cameras=("vil_camera", "fixed"), size=32, workers=2),
        progress=False,
    )
    assert (report.kept, report.recorded_now, report.source_success_rate) == (3, 3, 1.0)
    return path
