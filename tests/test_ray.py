"""The Ray executor: the same results as the local pool, retries after an actor's death (real Ray, 2 CPUs, loopback)."""

import os
import threading
from functools import partial
from pathlib import Path

import pytest

from dexvil.sim.env import env_from_config

ray = pytest.importorskip("ray")

from dexvil.core.errors import WorkerError
from dexvil.execution.executors import Resources
from dexvil.execution.workers import compute_threads, get_executor, run_jobs
from dexvil.experts import load_expert
from dexvil.sim.rollout import EnvConfig, run_episodes

ENV = partial(env_from_config, EnvConfig(task="door", camera=None))


def die_once_on_3(env, marker_dir, key):
    """Kills its own process (the actor) the first time it sees key 3."""
    marker = Path(marker_dir) / f"seen-{key}"
    if key == 3 and not marker.exists():
        marker.touch()
        os._exit(7)
    env.reset(seed=key)
    return key * key


def raise_on_2(env, marker_dir, key):
    if key == 2:
        raise RuntimeError("boom")
    return key


def what_this_actor_has(env, context, key):
    return (env, ray.get_runtime_context().get_assigned_resources(), os.environ.get("DEXVIL_EXECUTOR"),
            compute_threads())


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    import sys

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the jobs above travel by value
    ray.init(num_cpus=2, num_gpus=1, include_dashboard=False, _node_ip_address="127.0.0.1", logging_level="ERROR")
    yield
    ray.shutdown()


def test_rollouts_on_ray_equal_the_local_pool(monkeypatch):
    env, expert, seeds = EnvConfig(task="door", camera=None), load_expert("door"), range(4)
    local = run_episodes(env, expert, seeds, workers=2, progress=False)
    monkeypatch.setenv("DEXVIL_EXECUTOR", "ray")
    on_ray = run_episodes(env, expert, seeds, workers=2, progress=False)
    strip = lambda results: [(r.seed, r.success, r.goal_achieved_steps, r.episode_return) for r in results]
    assert strip(on_ray) == strip(local) and all(r.success for r in on_ray)


def test_a_dead_actor_is_replaced_and_its_job_retried(tmp_path):
    messages = []
    results = dict(run_jobs(die_once_on_3, ENV, str(tmp_path), range(6), workers=2, key_name="seed",
                            on_failure=messages.append, executor="ray"))
    assert results == {k: k * k for k in range(6)}
    assert len(messages) == 1 and messages[0].startswith("seed 3 failed (Ray actor died")


def test_a_job_that_fails_twice_stops_the_run(tmp_path):
    with pytest.raises(WorkerError, match="Seed 2 failed twice: RuntimeError: boom"):
        dict(run_jobs(raise_on_2, ENV, str(tmp_path), range(4), workers=2, key_name="seed", executor="ray"))


def test_each_actor_declares_its_resources_and_runs_nested_jobs_locally(monkeypatch):
    monkeypatch.setenv("DEXVIL_EXECUTOR", "ray")  # this process's choice; inside the actors it is local
    on_ray = get_executor(workers=2, resources=Resources(cpus=1, gpus=0.5))
    results = dict(on_ray.map(what_this_actor_has, [("door", 0), ("pen", 1)]))
    # One thread for training on its 1 CPU, not one per core of the node: actors that share a node do not contend.
    assert results == dict.fromkeys([("door", 0), ("pen", 1)], (None, {"CPU": 1.0, "GPU": 0.5}, "local", 1))


def test_actors_left_without_work_free_their_resources_for_the_waiting_ones():
    """Three workers of 2 CPUs each on 2 CPUs: one at a time, each released once nothing is left for it."""
    on_ray, results = get_executor("ray", workers=3, resources=Resources(cpus=2)), {}
    runner = threading.Thread(target=lambda: results.update(on_ray.map(what_this_actor_has, "abc")), daemon=True)
    runner.start()
    runner.join(timeout=180)  # a thread: a timeout signal cannot interrupt ray.wait
    assert not runner.is_alive(), "the actors waiting for CPUs never started"
    assert results == dict.fromkeys("abc", (None, {"CPU": 2.0}, "local", 2))


def test_a_sweep_runs_as_ray_tasks_retries_failures_and_resumes(tmp_path, capsys):
    from dexvil.core.errors import DexvilError
    from dexvil.experiments.plan import plan
    from dexvil.experiments.reproduce import reproduce

    touch, no_touch = plan("fig5", ("pen",), 1)
    blocked = touch.run_folder(tmp_path)
    blocked.parent.mkdir(parents=True)
    blocked.write_text("a file where the run folder should be")  # this run fails, both times
    with pytest.raises(DexvilError, match=r"1 run\(s\) failed: Run fig5 pen touch seed 0 failed twice: .*; then: "):
        reproduce("fig5", ("pen",), 1, "smoke", tmp_path, progress=False, executor="ray")
    assert (no_touch.folder(tmp_path) / "result.json").is_file(), "the other run went on"
    assert "run fig5 pen touch seed 0 failed (" in capsys.readouterr().err, "the first failure is reported"
    blocked.unlink()
    stamp = (no_touch.folder(tmp_path) / "result.json").stat().st_mtime_ns
    results = reproduce("fig5", ("pen",), 1, "smoke", tmp_path, progress=False, executor="ray")
    assert sorted(r["name"] for r in results) == ["no-touch", "touch"] and all(len(r["curve"]) == 2 for r in results)
    assert (no_touch.folder(tmp_path) / "result.json").stat().st_mtime_ns == stamp, "a finished run is skipped"
