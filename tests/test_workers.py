"""The worker pool: results, crash reports and retries, with real worker processes."""

import os
import threading
import time
from functools import partial
from pathlib import Path

import pytest

from dexvil.core.errors import JobsFailed, UnknownExecutor, WorkerError
from dexvil.execution.workers import LocalExecutor, get_executor, run_jobs
from dexvil.sim.env import env_from_config
from dexvil.sim.rollout import EnvConfig

ENV = partial(env_from_config, EnvConfig(task="door", camera=None))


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


def die_while_busy(env, marker_dir, key):
    """Key 0 kills its worker from a timer thread, outside the job's own control flow, before replying."""
    marker = Path(marker_dir) / "died"
    if key == 0 and not marker.exists():
        marker.touch()
        threading.Timer(0.05, os._exit, args=(9,)).start()
    time.sleep(0.2)
    return key


def die_once_idle(env, marker_dir, key):
    """Key 0 replies, then its worker dies 0.1 s later, idle; key 1 fails once after 1 s, so it is pending again
    while key 0's worker lies dead."""
    marker = Path(marker_dir) / f"seen-{key}"
    first = not marker.exists()
    marker.touch()
    if key == 0 and first:
        threading.Timer(0.1, os._exit, args=(9,)).start()
    if key == 1 and first:
        time.sleep(1.0)
        raise RuntimeError("once")
    return key


def test_results_are_complete_in_any_order(tmp_path):
    results = dict(run_jobs(square_after_steps, ENV, str(tmp_path), range(6), workers=2))
    assert results == {k: k * k for k in range(6)}


def test_dead_worker_is_reported_and_its_job_retried(tmp_path):
    messages = []
    results = dict(run_jobs(die_once_on_3, ENV, str(tmp_path), range(6), workers=2, key_name="seed",
                            on_failure=messages.append))
    assert results == {k: k * k for k in range(6)}
    assert messages == ["seed 3 failed (worker process died (exit code 7)); retrying it once"]


def test_worker_killed_by_a_thread_while_busy_is_replaced_and_its_job_retried(tmp_path):
    messages = []
    results = dict(run_jobs(die_while_busy, ENV, str(tmp_path), range(8), workers=2, on_failure=messages.append))
    assert results == {k: k for k in range(8)}
    assert messages == ["job 0 failed (worker process died (exit code 9)); retrying it once"]


def test_worker_that_died_idle_is_replaced_before_it_is_given_a_job(tmp_path):
    messages = []
    results = dict(run_jobs(die_once_idle, ENV, str(tmp_path), range(2), workers=2, on_failure=messages.append))
    assert results == {0: 0, 1: 1}
    assert len(messages) == 2 and messages[0].startswith("job 1 failed (RuntimeError: once")
    assert messages[1] == "a worker process died while idle (exit code 9); started a new one"


def test_a_job_failing_twice_stops_with_its_key_and_error(tmp_path):
    messages = []
    with pytest.raises(WorkerError, match=r"Job 2 failed twice: RuntimeError: boom .*test_workers.py"):
        dict(run_jobs(raise_on_2, ENV, str(tmp_path), range(4), workers=2, on_failure=messages.append))
    assert len(messages) == 1 and messages[0].startswith("job 2 failed (RuntimeError: boom")


def test_env_that_cannot_be_built_is_a_clear_error():
    with pytest.raises(WorkerError, match="could not build its env: ConfigError: Unknown camera 'nope'"):
        list(run_jobs(square_after_steps, partial(env_from_config, EnvConfig(task="door", camera="nope")), None, range(2), workers=2))


def env_that_hangs():
    time.sleep(60)


def test_a_worker_that_hangs_while_starting_is_a_clear_error():
    start = time.perf_counter()
    with pytest.raises(WorkerError, match=r"A worker did not start within 1 s .*retry with --workers 1"):
        list(run_jobs(square_after_steps, env_that_hangs, None, range(2), workers=2, startup_timeout=1.0))
    assert time.perf_counter() - start < 8, "the hung workers are stopped at once, not waited for"


def shout_unless_b(env, suffix, key):
    """Needs no env; fails on key "b"."""
    if key == "b":
        raise RuntimeError(f"no {key}")
    return (env, key.upper() + suffix)


def test_keys_are_any_hashable_jobs_need_no_env_and_keep_going_names_what_failed_twice():
    results, started, messages = {}, [], []
    executor = get_executor("local", workers=2)
    assert executor == LocalExecutor(workers=2)
    with pytest.raises(JobsFailed, match=r"^1 word\(s\) failed: Word b failed twice: RuntimeError: no b .*; then: "):
        for key, value in executor.map(shout_unless_b, ["a", "b", "c"], context="!", key_name="word",
                                       on_failure=messages.append, on_start=started.append, keep_going=True):
            results[key] = value
    assert results == {"a": (None, "A!"), "c": (None, "C!")}, "the others finished"
    assert sorted(started) == ["a", "b", "b", "c"] and len(messages) == 1


def process_of(env, context, key):
    return os.getpid()


def test_one_worker_runs_here_without_retries():
    here = get_executor("local", workers=1)
    assert dict(here.map(process_of, [("a", 1), ("b", 2)])) == {("a", 1): os.getpid(), ("b", 2): os.getpid()}
    with pytest.raises(RuntimeError, match="no b"):  # the job's own error, with its traceback
        dict(here.map(shout_unless_b, ["a", "b"], context="?", keep_going=True))


def test_an_unknown_executor_is_one_sentence(monkeypatch):
    with pytest.raises(UnknownExecutor, match=r"^Unknown executor 'dask': choose one of local, ray\.$"):
        get_executor("dask")
    monkeypatch.setenv("DEXVIL_EXECUTOR", "dask")
    with pytest.raises(UnknownExecutor, match=r"^Unknown executor 'dask' in \$DEXVIL_EXECUTOR: choose one of local"):
        list(run_jobs(square_after_steps, ENV, None, range(2)))


def test_a_script_without_a_main_guard_is_named_when_its_workers_die_at_start(tmp_path):
    """Spawned workers import the calling script; without a guard its top-level code runs again in each one."""
    import subprocess
    import sys
    import textwrap

    script = tmp_path / "no_guard.py"
    script.write_text(textwrap.dedent("""
        import numpy as np
        from dexvil.jobs.evaluate import evaluate

        def zero(obs):
            return np.zeros(28, np.float32)

        evaluate(zero, "door", episodes=2, workers=2, size=32, progress=False)
    """))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode != 0
    assert (f'A worker died while starting (exit code 1): {script} has no `if __name__ == "__main__":` guard'
            in done.stderr), done.stderr[-2000:]
