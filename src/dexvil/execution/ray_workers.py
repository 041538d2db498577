"""The Ray backend of `dexvil.execution.executors` (optional extra `dexvil[ray]`).

One long-lived actor per worker declares its `Resources`, builds its env (and GL context) once and runs keyed
jobs, as the local process pool does; the job's context (a policy, say) goes to the object store once and is
shared by all actors. Inside an actor $DEXVIL_EXECUTOR is local, so a job's own jobs (a run's rollouts) use
local processes. An actor that dies mid-job is replaced and its job retried once on another actor; a job that
raises is retried once; an actor with nothing left to run is released, so actors waiting for resources can
start; finished results are yielded as they arrive, so the caller never loses them. Ray is started locally
unless RAY_ADDRESS names a cluster.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from dexvil.core.errors import DexvilError
from dexvil.execution.executors import EXECUTOR_VARIABLE, ONE_CPU, EnvFactory, Job, K, Resources, build_env
from dexvil.execution.retry import RetryOnce

try:
    import ray
    from ray.exceptions import RayActorError, RayTaskError
except ImportError as error:  # pragma: no cover - depends on the installed extras
    raise DexvilError("The Ray executor needs Ray: pip install 'dexvil[ray]'.") from error


class _EnvActor:
    """Holds one env; runs `job(env, context, key)`."""

    def __init__(self, job: Job, make_env: EnvFactory | None, context: Any) -> None:
        self.job, self.context = job, context
        self.env = build_env(make_env)

    def run(self, key: Any) -> Any:
        return self.job(self.env, self.context, key)


def ensure_ray() -> None:
    """Connect to RAY_ADDRESS, or start a local Ray instance, once per process."""
    if not ray.is_initialized():
        ray.init(address=os.environ.get("RAY_ADDRESS"), include_dashboard=False, logging_level="ERROR",
                 log_to_driver=False)


@dataclass(frozen=True)
class RayExecutor:
    """`workers` Ray actors, each declaring `resources` (see `dexvil.execution.workers.get_executor`)."""

    workers: int = 1
    resources: Resources = ONE_CPU

    def map(self, job: Job, keys: Iterable[K], *, make_env: EnvFactory | None = None, context: Any = None,
            key_name: str = "job", label: Callable[[K], str] = str, on_failure: Callable[[str], None] | None = None,
            on_start: Callable[[K], None] | None = None, keep_going: bool = False) -> Iterator[tuple[K, Any]]:
        """See `dexvil.execution.executors.Executor.map`."""
        pending: deque[K] = deque(keys)
        if not pending:
            return
        ensure_ray()
        actor_class = ray.remote(num_cpus=self.resources.cpus, num_gpus=self.resources.gpus, max_restarts=0,
                                 runtime_env={"env_vars": {EXECUTOR_VARIABLE: "local"}})(_EnvActor)
        shared = ray.put(context)
        retry = RetryOnce(key_name, on_failure or (lambda message: None), label, keep_going)
        start = on_start or (lambda key: None)
        idle = [actor_class.remote(job, make_env, shared) for _ in range(min(self.workers, len(pending)))]
        running: dict[Any, tuple[Any, K]] = {}
        try:
            while pending or running:
                while pending and idle:
                    actor, key = idle.pop(), pending.popleft()
                    start(key)
                    running[actor.run.remote(key)] = (actor, key)
                (ready,), _ = ray.wait(list(running), num_returns=1)
                actor, key = running.pop(ready)
                failure = None
                try:
                    result = ray.get(ready)
                except RayActorError as error:
                    ray.kill(actor)
                    actor, failure = None, f"Ray actor died ({_first_line(error)})"
                except RayTaskError as error:
                    failure = _first_line(error.cause if error.cause is not None else error)
                if actor is not None:
                    idle.append(actor)
                if failure is not None and retry.failed(key, failure):
                    pending.appendleft(key)
                if pending and actor is None:
                    idle.append(actor_class.remote(job, make_env, shared))  # in place of the dead one
                elif not pending:
                    _release(idle)  # nothing left for them: free their resources for actors still waiting
                if failure is None:
                    yield key, result
            retry.finish()
        finally:
            _release(idle + [actor for actor, _ in running.values()])


def _release(actors: list[Any]) -> None:
    """Kill `actors` (freeing their resources) and empty the list."""
    for actor in actors:
        ray.kill(actor)
    actors.clear()


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0] if text else ''}"
