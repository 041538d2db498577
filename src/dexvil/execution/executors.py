"""The executor interface: map a keyed job over workers, with one retry policy, yielding results as they finish.

A job is a module-level function `job(env, context, key) -> result`: an episode to roll out (key = seed), an
episode to re-render (key = index), a run of a sweep (key = `RunSpec`); keys are any hashable values. Each
worker builds its env once (`make_env`, picklable; None for jobs that need no env, which then get env=None)
and receives the context once. A job whose worker dies or that raises is reported and retried once
(`dexvil.execution.retry.RetryOnce`). Backends: local processes (`dexvil.execution.workers.LocalExecutor`) and Ray actors
(`dexvil.execution.ray_workers.RayExecutor`); `dexvil.execution.workers.get_executor` picks one by name or $DEXVIL_EXECUTOR.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

EXECUTORS = ("local", "ray")
EXECUTOR_VARIABLE = "DEXVIL_EXECUTOR"

K = TypeVar("K", bound=Hashable)
Job = Callable[[Any, Any, Any], Any]
EnvFactory = Callable[[], Any]


@dataclass(frozen=True)
class Resources:
    """What each worker declares: CPU cores and GPUs (a fraction packs several workers on one GPU).

    Ray reserves them for each actor; local processes ignore them.
    """

    cpus: float = 1.0
    gpus: float = 0.0


ONE_CPU = Resources()
"""What a worker declares unless told otherwise."""


class Executor(Protocol):
    """Runs keyed jobs on its workers."""

    def map(
        self,
        job: Job,
        keys: Iterable[K],
        *,
        make_env: EnvFactory | None = None,
        context: Any = None,
        key_name: str = "job",
        label: Callable[[K], str] = str,
        on_failure: Callable[[str], None] | None = None,
        on_start: Callable[[K], None] | None = None,
        keep_going: bool = False,
    ) -> Iterator[tuple[K, Any]]:
        """Yield `(key, job(env, context, key))` for every key, in completion order.

        `on_failure` gets one sentence per failed job (named "<key_name> <label(key)>") or lost worker;
        `on_start(key)` is called as a key is handed to a worker. A job that fails twice raises `WorkerError`
        at once, or with `keep_going` lets the others finish and then raises `JobsFailed` naming each.
        """
        ...


def build_env(make_env: EnvFactory | None) -> Any:
    """`make_env()`, or None for jobs that need no env."""
    return None if make_env is None else make_env()


def close_env(env: Any) -> None:
    """Close what `build_env` built."""
    if env is not None:
        env.close()
