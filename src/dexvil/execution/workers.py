"""Local processes for `dexvil.execution.executors`, the choice of executor, and `run_jobs`, the entry point of rollouts.

Each worker is a long-lived process that builds its env (and GL context) once: GL contexts do not survive
`fork`, so workers start with `spawn`. A worker that dies or raises is reported with its key and the job
retried once, in a new worker when the old one died. With one worker everything runs in this process (no
isolation, no retries). Workers ignore Ctrl-C, so the parent decides what to keep.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import traceback
from collections import deque
from collections.abc import Callable, Hashable, Iterable, Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

from dexvil.core.errors import ConfigError, UnknownExecutor, WorkerError
from dexvil.execution.executors import (
    EXECUTOR_VARIABLE,
    EXECUTORS,
    ONE_CPU,
    EnvFactory,
    Executor,
    Job,
    K,
    Resources,
    build_env,
    close_env,
)
from dexvil.execution.retry import RetryOnce

STARTUP_TIMEOUT_S = 180.0


@dataclass
class _Worker:
    process: multiprocessing.Process
    connection: Connection
    key: Hashable | None = None
    ready: bool = False
    """It has built its env and waits for jobs."""


def available_cores() -> int:
    """CPU cores this process may run on (the default number of workers)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS and Windows have no affinity mask
        return os.cpu_count() or 1


def compute_threads() -> int:
    """Threads for this process's tensor maths: $OMP_NUM_THREADS where it is set (Ray sets it to the CPUs it gave a
    task, so tasks that share a node do not oversubscribe it), else every core this process may run on."""
    granted = os.environ.get("OMP_NUM_THREADS", "")
    return int(granted) if granted.isdecimal() and int(granted) > 0 else available_cores()


def report_above(bar: Any) -> Callable[[str], None]:
    """An `on_failure` that prints above a tqdm bar, on stderr."""
    return lambda message: bar.write(message, file=sys.stderr)


def get_executor(name: str | None = None, *, workers: int = 1, resources: Resources = ONE_CPU,
                 startup_timeout: float = STARTUP_TIMEOUT_S) -> Executor:
    """The executor called `name` (by default $DEXVIL_EXECUTOR, else local) with `workers` workers.

    "local": spawned processes (`startup_timeout`: how long each may take to build its env; `resources` are
    ignored); "ray": one Ray actor per worker, each declaring `resources` (needs `dexvil[ray]`).
    """
    chosen = name or os.environ.get(EXECUTOR_VARIABLE) or "local"
    if chosen not in EXECUTORS:
        source = "" if name else f" in ${EXECUTOR_VARIABLE}"
        raise UnknownExecutor(f"Unknown executor {chosen!r}{source}: choose one of {', '.join(EXECUTORS)}.")
    if workers < 1:
        raise ConfigError(f"workers must be at least 1, got {workers}.")
    if chosen == "ray":
        from dexvil.execution.ray_workers import RayExecutor

        return RayExecutor(workers, resources)
    return LocalExecutor(workers, startup_timeout)


def run_jobs(
    job: Job,
    make_env: EnvFactory | None,
    context: Any,
    keys: Iterable[K],
    *,
    workers: int = 1,
    key_name: str = "job",
    on_failure: Callable[[str], None] | None = None,
    startup_timeout: float = STARTUP_TIMEOUT_S,
    executor: str | None = None,
) -> Iterator[tuple[K, Any]]:
    """Yield `(key, job(env, context, key))` for every key, in completion order, from `workers` workers of
    `get_executor(executor)`; a job that fails twice stops the run (see `dexvil.execution.executors.Executor.map`)."""
    chosen = get_executor(executor, workers=workers, startup_timeout=startup_timeout)
    return chosen.map(job, keys, make_env=make_env, context=context, key_name=key_name, on_failure=on_failure)


@dataclass(frozen=True)
class LocalExecutor:
    """`workers` spawned processes, or this process alone when `workers` is 1 (see `get_executor`)."""

    workers: int = 1
    startup_timeout: float = STARTUP_TIMEOUT_S

    def map(self, job: Job, keys: Iterable[K], *, make_env: EnvFactory | None = None, context: Any = None,
            key_name: str = "job", label: Callable[[K], str] = str, on_failure: Callable[[str], None] | None = None,
            on_start: Callable[[K], None] | None = None, keep_going: bool = False) -> Iterator[tuple[K, Any]]:
        """See `dexvil.execution.executors.Executor.map`; in this process a job that raises stops the run, unretried."""
        keys = list(keys)
        start = on_start or (lambda key: None)
        if self.workers > 1 and len(keys) > 1:
            retry = RetryOnce(key_name, on_failure or (lambda message: None), label, keep_going)
            yield from _run_pool(job, make_env, context, keys, min(self.workers, len(keys)), retry, start,
                                 self.startup_timeout)
        elif keys:
            yield from _run_here(job, make_env, context, keys, start)


def _run_here(job: Job, make_env: EnvFactory | None, context: Any, keys: list[K],
              start: Callable[[K], None]) -> Iterator[tuple[K, Any]]:
    env = build_env(make_env)
    try:
        for key in keys:
            start(key)
            yield key, job(env, context, key)
    finally:
        close_env(env)


def _run_pool(
    job: Job,
    make_env: EnvFactory | None,
    context: Any,
    keys: list[K],
    size: int,
    retry: RetryOnce,
    on_start: Callable[[K], None],
    startup_timeout: float,
) -> Iterator[tuple[K, Any]]:
    spawn = multiprocessing.get_context("spawn")
    pending: deque[K] = deque(keys)
    pool: list[_Worker] = []

    def start() -> _Worker:
        parent_end, child_end = spawn.Pipe()
        process = spawn.Process(target=_worker_main, args=(child_end, job, make_env, context), daemon=True)
        process.start()
        child_end.close()
        return _Worker(process, parent_end)

    def fail(worker: _Worker, reason: str) -> None:
        key = worker.key
        worker.key = None
        if key is not None and retry.failed(key, reason):
            pending.appendleft(key)

    def replace(worker: _Worker) -> _Worker:
        worker.connection.close()
        fresh = start()
        _wait_until_ready([fresh], startup_timeout)
        pool[pool.index(worker)] = fresh
        return fresh

    try:
        pool = [start() for _ in range(size)]
        _wait_until_ready(pool, startup_timeout)
        while pending or any(w.key is not None for w in pool):
            for worker in list(pool):
                if worker.key is not None or not pending:
                    continue
                if not worker.process.is_alive():
                    retry.report(f"a worker process died while idle (exit code {worker.process.exitcode}); "
                                 "started a new one")
                    worker = replace(worker)
                worker.key = pending.popleft()
                on_start(worker.key)
                try:
                    worker.connection.send(worker.key)
                except OSError:
                    fail(worker, f"worker process died (exit code {worker.process.exitcode})")
                    replace(worker)
            busy = [w for w in pool if w.key is not None]
            waitables = {w.connection: w for w in busy} | {w.process.sentinel: w for w in busy}
            for ready in wait(list(waitables)):
                worker = waitables[ready]
                if worker.key is None:
                    continue  # already handled through its other handle
                message = _receive(worker)
                if message is None:  # the process died
                    fail(worker, f"worker process died (exit code {worker.process.exitcode})")
                    replace(worker)
                elif message[0] == "ok":
                    key = worker.key
                    worker.key = None
                    yield key, message[1]
                else:
                    fail(worker, message[1])
        retry.finish()
    finally:
        _stop(pool)


def _receive(worker: _Worker) -> tuple[str, Any] | None:
    """The worker's message, or None when its process has died."""
    try:
        if worker.connection.poll():
            return worker.connection.recv()
    except (EOFError, OSError):
        pass
    worker.process.join(timeout=5.0)
    return None


def _wait_until_ready(pool: list[_Worker], timeout: float) -> None:
    for worker in pool:
        if not worker.connection.poll(timeout):
            raise WorkerError(
                f"A worker did not start within {timeout:.0f} s (building its env and GL context hung; "
                "some EGL drivers hang with parallel contexts): retry with --workers 1 or MUJOCO_GL=osmesa."
            )
        try:
            status, detail = worker.connection.recv()
        except (EOFError, OSError):
            worker.process.join(timeout=5.0)
            raise WorkerError(_died_at_start(worker.process.exitcode)) from None
        if status != "ready":
            raise WorkerError(f"A worker could not build its env: {detail}")
        worker.ready = True


def _stop(pool: list[_Worker]) -> None:
    """Idle workers are asked to stop; busy ones (an interrupted run) and those still starting are terminated
    at once."""
    for worker in pool:
        if worker.key is not None or not worker.ready:
            worker.process.terminate()
            continue
        try:
            worker.connection.send(None)
        except (OSError, ValueError):
            pass
    for worker in pool:
        worker.process.join(timeout=5)
        if worker.process.is_alive():
            worker.process.terminate()
            worker.process.join(timeout=5)
        worker.connection.close()


def _died_at_start(exitcode: int | None) -> str:
    """Why a worker died before it could say so: a script without a `__main__` guard where that is the cause."""
    script = getattr(sys.modules.get("__main__"), "__file__", None)
    if script and os.path.isfile(script):
        with open(script, errors="replace") as file:
            guarded = "__main__" in file.read()
        if not guarded:
            return (f"A worker died while starting (exit code {exitcode}): {script} has no `if __name__ == "
                    "\"__main__\":` guard, and each worker process starts by importing it (Python's spawn), which "
                    "runs its top-level code again; put the calls that start work under that guard, or use one worker.")
    return (f"A worker died while starting (exit code {exitcode}); its own error is printed above: run with "
            "--workers 1 to see it in this process.")


def _worker_main(connection: Connection, job: Job, make_env: EnvFactory | None, context: Any) -> None:
    """Build the env once, then run one job per key received; None or EOF stops."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        env = build_env(make_env)
    except Exception as error:
        connection.send(("failed", f"{type(error).__name__}: {error}"))
        return
    connection.send(("ready", None))
    try:
        while True:
            try:
                key = connection.recv()
            except (EOFError, OSError):
                return  # the parent is gone
            if key is None:
                return
            try:
                connection.send(("ok", job(env, context, key)))
            except Exception as error:
                last = traceback.extract_tb(error.__traceback__)[-1]
                connection.send(("error", f"{type(error).__name__}: {error} (at {last.filename}:{last.lineno})"))
    finally:
        close_env(env)
