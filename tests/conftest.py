"""Test set-up: the expert files come from a local mirror when there is one, else from their public URLs.

`DEXVIL_EXPERTS_URL` names the mirror (the Makefile sets it to the workspace's copy when one sits beside the
checkout); set to an empty value, or with no copy beside the checkout, the tests download the published files
once into the user cache, as a user's machine does. Converted experts go to a fresh cache per test session.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time
import warnings
from pathlib import Path

import pytest

WORKSPACE_MIRROR = Path(__file__).resolve().parents[2] / "shared" / "experts"
# Before dexvil is imported anywhere: nothing of the caller's rendering, executor or DDP settings leaks in.
for _inherited in ("MUJOCO_GL", "LP_NUM_THREADS", "DEXVIL_EXECUTOR", "RAY_ADDRESS", "WORLD_SIZE", "RANK", "LOCAL_RANK",
                   "MASTER_ADDR", "MASTER_PORT", "DEXVIL_DDP_RENDEZVOUS"):
    os.environ.pop(_inherited, None)
if "DEXVIL_EXPERTS_URL" not in os.environ and (WORKSPACE_MIRROR / "hand_dapg").is_dir():
    os.environ["DEXVIL_EXPERTS_URL"] = str(WORKSPACE_MIRROR)

import dexvil

assert dexvil.__version__


@pytest.fixture(scope="session")
def experts_dir() -> Path:
    """A folder of the original expert files, laid out like the manifest's paths."""
    from dexvil.experts import ExpertFetchError, mirror_experts

    source = os.environ.get("DEXVIL_EXPERTS_URL", "").removeprefix("file://")
    if source:
        if not (Path(source) / "hand_dapg").is_dir():
            pytest.fail(f"DEXVIL_EXPERTS_URL={source} holds no expert files (hand_dapg/...): fix it, or unset it "
                        "to download the published files.")
        return Path(source)
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "dexvil-test-experts"
    try:
        return mirror_experts(cache)
    except ExpertFetchError as error:
        pytest.fail(f"This machine seems offline: the published expert files could not be downloaded. {error}")


@pytest.fixture(scope="session", autouse=True)
def session_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Every test session converts experts into its own fresh cache."""
    cache = tmp_path_factory.mktemp("dexvil-cache")
    os.environ["DEXVIL_CACHE_DIR"] = str(cache)
    return cache


@pytest.fixture(scope="session")
def door_dataset(tmp_path_factory, session_cache) -> Path:
    """3 door expert episodes at 32×32 from two cameras, collected by 2 workers (read-only for tests)."""
    from dexvil.jobs.collect import CollectConfig, collect

    path = tmp_path_factory.mktemp("data") / "door.hdf5"
    report = collect(
        CollectConfig(task="door", episodes=3, out=path, cameras=("vil_camera", "fixed"), size=32, workers=2),
        progress=False,
    )
    assert (report.kept, report.recorded_now, report.source_success_rate) == (3, 3, 1.0)
    return path


@pytest.fixture(autouse=True)
def sigint_restored(request):
    """No test leaves this process's Ctrl-C handling changed for the next (said as a warning, then restored)."""
    before = signal.getsignal(signal.SIGINT)
    yield
    after = signal.getsignal(signal.SIGINT)
    if after is not before:
        signal.signal(signal.SIGINT, before)
        warnings.warn(f"{request.node.nodeid} left SIGINT's handler set to {after!r}; restored", stacklevel=1)


@pytest.fixture
def start_cli():
    """Starts a command in a subprocess of its own process group, its stderr read line by line by a thread
    (tqdm's carriage returns end lines too); whatever is left of the group is killed when the test ends,
    passed or failed."""
    started = []

    def start(argv: list[str]):
        # Ctrl-C as in a terminal: the child starts with SIGINT's default action, whatever this process
        # inherited (an ignored SIGINT stays ignored across exec, and Python then never raises KeyboardInterrupt).
        process = subprocess.Popen(argv, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                                   start_new_session=True,
                                   preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # noqa: PLW1509 (one call, no locks)
        started.append(process)
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(iter(process.stderr.readline, "")), daemon=True)
        reader.start()
        return process, lines, reader

    yield start
    for process in started:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)  # the group outlives its leader: workers too
        process.wait(timeout=30)


def wait_for_line(process: subprocess.Popen, lines: list[str], text: str, timeout: float = 240) -> None:
    """Wait until a line of the process's stderr contains `text` (fail if it exits or takes `timeout` s)."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        if any(text in line for line in list(lines)):
            return
        assert process.poll() is None, "".join(lines)
        time.sleep(0.2)
    pytest.fail(f"no line with {text!r} within {timeout:.0f} s")
