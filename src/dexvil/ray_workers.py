"""The Ray backend of `dexvil.workers.run_jobs` (optional extra `dexvil[ray]`).

One long-lived actor per worker builds its env (and GL context) once and runs
keyed jobs, as the local process pool does; the job's context (a policy, say)
goes to the object store once and is shared by all actors. An actor that dies
mid-job is replaced and its job retried once on another actor; a job that
raises is retried once; finished results are yielded as they arrive, so the
caller never loses them. Ray is started locally unless `address` names a
cluster (or `RAY_ADDRESS` is set).
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any

from dexvil.errors import DexvilError, WorkerError
from dexvil.retry import RetryOnce

try:
    import ray
    from ray.exceptions import RayActorError, RayTaskError
except ImportError as error:  # pragma: no cover - depends on the installed extras
    raise DexvilError("The Ray executor needs Ray: pip install 'dexvil[ray]'.") from error


class _EnvActor:
    """Holds one env; runs `job(env, context, key)`."""

    def __init__(self, job: Callable, make_env: Callable, context: Any) -> None:
        self.job, self.context = job, context
        self.env = make_env()

    def run(self, key: int) -> Any:
        return self.job(self.env, self.context, key)


def ensure_ray(address: str | None = None) -> None:
    """Connect to `address` (or RAY_ADDRESS), or start a local Ray instance, once per process."""
    if not ray.is_initialized():
        ray.init(address=address or os.environ.get("RAY_ADDRESS"), include_dashboard=False,
                 logging_level="ERROR", log_to_driver=False)


def run_on_ray(job: Callable, make_env: Callable, context: Any, keys: list[int], size: int, key_name: str,
               report: Callable[[str], None], address: str | None = None) -> Iterator[tuple[int, Any]]:
    """Yield `(key, job(env, context, key))` for every key, in completion order, from `size` Ray actors."""
    ensure_ray(address)
    actor_class = ray.remote(num_cpus=1, max_restarts=0)(_EnvActor)
    shared = ray.put(context)
    pending: deque[int] = deque(keys)
    retry = RetryOnce(key_name, report)
    idle = [actor_class.remote(job, make_env, shared) for _ in range(size)]
    running: dict[Any, tuple[Any, int]] = {}

    def fail(key: int, reason: str) -> None:
        if not retry.may_retry(key, reason):
            raise WorkerError(retry.failed_twice(key, reason))
        pending.appendleft(key)

    try:
        while pending or running:
            while pending and idle:
                actor, key = idle.pop(), pending.popleft()
                running[actor.run.remote(key)] = (actor, key)
            (ready,), _ = ray.wait(list(running), num_returns=1)
            actor, key = running.pop(ready)
            try:
                result = ray.get(ready)
            except RayActorError as error:
                fail(key, f"Ray actor died ({_first_line(error)})")
                ray.kill(actor)
                idle.append(actor_class.remote(job, make_env, shared))
                continue
            except RayTaskError as error:
                fail(key, _first_line(error.cause if error.cause is not None else error))
                idle.append(actor)
                continue
            idle.append(actor)
            yield key, result
    finally:
        for actor in idle + [actor for actor, _ in running.values()]:
            ray.kill(actor)


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0] if text else ''}"
