"""The worker pool: results, crash reports and retries, with real worker processes."""

import os
from pathlib import Path

import pytest

from dexvil.rollout import EnvConfig
from dexvil.workers import WorkerError, run_jobs

ENV = EnvConfig(task="door", camera=None).make


def square_after_steps(env, marker_dir, key):
    env.reset(seed=key)
    env.step(env.action_space.sample() * 0)
    return key * key


def die_once_on_3(env, marker_dir, key):
    """Kills its own process the first time it sees key 3."""
    marker = Path(marker_dir) / f"seen-{key}"
    if key == 3 and not marker.exists():
        marker.touch()
        os._exit(7)
    return key * key


def raise_on_2(env, marker_dir, key):
    if key == 2:
        raise RuntimeError("boom")
    return key


def die_after_replying(env, marker_dir, key):
    """Key 0 kills its worker just after replying, while it takes (or waits for) its next job."""
    marker = Path(marker_dir) / "died"
    if key == 0 and not marker.exists():
        marker.touch()
        import threading

        threading.Timer(0.05, os._exit, args=(9,)).start()
    return key


def test_results_are_complete_in_any_order(tmp_path):
    results = dict(run_jobs(square_after_steps, ENV, str(tmp_path), range(6), workers=2))
    assert results == {k: k * k for k in range(6)}


def test_dead_worker_is_reported_and_its_job_retried(tmp_path):
    retries = []
    results = dict(run_jobs(die_once_on_3, ENV, str(tmp_path), range(6), workers=2,
                            on_retry=lambda key, why: retries.append((key, why))))
    assert results == {k: k * k for k in range(6)}
    assert retries == [(3, "worker process died (exit code 7)")]


def test_worker_dying_between_jobs_is_replaced(tmp_path):
    results = dict(run_jobs(die_after_replying, ENV, str(tmp_path), range(8), workers=2))
    assert results == {k: k for k in range(8)}


def test_a_job_failing_twice_stops_with_its_key_and_error(tmp_path):
    retries = []
    with pytest.raises(WorkerError, match=r"key 2 failed twice: RuntimeError: boom .*test_workers.py"):
        dict(run_jobs(raise_on_2, ENV, str(tmp_path), range(4), workers=2, on_retry=lambda k, w: retries.append(k)))
    assert retries == [2]


def test_env_that_cannot_be_built_is_a_clear_error():
    with pytest.raises(WorkerError, match="could not build its env: ValueError: Unknown camera 'nope'"):
        list(run_jobs(square_after_steps, EnvConfig(task="door", camera="nope").make, None, range(2), workers=2))
