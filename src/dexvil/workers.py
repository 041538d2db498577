"""Long-lived worker processes, each holding one env, running keyed jobs.

A job is a module-level function `job(env, context, key) -> result`: an
episode to roll out (key = seed) or to re-render (key = episode index). Each
worker builds its env (and GL context) once, inside the worker: GL contexts do
not survive `fork`, so workers start with `spawn`. A worker that dies or
raises is reported with its key and the job retried once, in a new worker
when the old one died; a second failure stops the run with a clear error.
Workers ignore Ctrl-C, so the parent decides what to keep.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

from dexvil.errors import WorkerError
from dexvil.retry import RetryOnce

STARTUP_TIMEOUT_S = 180.0
EXECUTORS = ("local", "ray")
EXECUTOR_VARIABLE = "DEXVIL_EXECUTOR"

Job = Callable[[Any, Any, int], Any]
EnvFactory = Callable[[], Any]


@dataclass
class _Worker:
    process: multiprocessing.Process
    connection: Connection
    key: int | None = None


def available_cores() -> int:
    """CPU cores this process may run on (the default number of workers)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS and Windows have no affinity mask
        return os.cpu_count() or 1


def report_above(bar: Any) -> Callable[[str], None]:
    """An `on_failure` that prints above a tqdm bar, on stderr."""
    return lambda message: bar.write(message, file=sys.stderr)


def run_jobs(
    job: Job,
    make_env: EnvFactory,
    context: Any,
    keys: Iterable[int],
    *,
    workers: int = 1,
    key_name: str = "job",
    on_failure: Callable[[str], None] | None = None,
    startup_timeout: float = STARTUP_TIMEOUT_S,
    executor: str | None = None,
) -> Iterator[tuple[int, Any]]:
    """Yield `(key, job(env, context, key))` for every key, in completion order.

    `make_env` must be picklable (a frozen config's bound `make`, say).
    `on_failure` gets one sentence per worker death or failed job (named
    "<key_name> <key>"). `executor` is "local" (spawned processes; with
    `workers=1` everything runs in this process: no isolation, no retries) or
    "ray" (one Ray actor per worker, see `dexvil.ray_workers`); by default
    $DEXVIL_EXECUTOR, else local.
    """
    keys = list(keys)
    executor = executor or os.environ.get(EXECUTOR_VARIABLE) or "local"
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}.")
    if executor not in EXECUTORS:
        raise ValueError(f"Unknown executor {executor!r}: choose one of {', '.join(EXECUTORS)}.")
    report = on_failure or (lambda message: None)
    if executor == "ray" and keys:
        from dexvil.ray_workers import run_on_ray

        yield from run_on_ray(job, make_env, context, keys, min(workers, len(keys)), key_name, report)
    elif workers == 1 or len(keys) <= 1:
        yield from _run_here(job, make_env, context, keys)
    else:
        yield from _run_pool(job, make_env, context, keys, min(workers, len(keys)), key_name, report, startup_timeout)


def _run_here(job: Job, make_env: EnvFactory, context: Any, keys: list[int]) -> Iterator[tuple[int, Any]]:
    env = make_env()
    try:
        for key in keys:
            yield key, job(env, context, key)
    finally:
        env.close()


def _run_pool(
    job: Job,
    make_env: EnvFactory,
    context: Any,
    keys: list[int],
    size: int,
    key_name: str,
    report: Callable[[str], None],
    startup_timeout: float,
) -> Iterator[tuple[int, Any]]:
    spawn = multiprocessing.get_context("spawn")
    pending: deque[int] = deque(keys)
    retry = RetryOnce(key_name, report)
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
        if key is None:
            return
        if not retry.may_retry(key, reason):
            raise WorkerError(retry.failed_twice(key, reason))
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
                    report(f"a worker process died while idle (exit code {worker.process.exitcode}); started a new one")
                    worker = replace(worker)
                worker.key = pending.popleft()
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
            raise WorkerError(
                f"A worker died while starting (exit code {worker.process.exitcode}): run with --workers 1 to see why."
            ) from None
        if status != "ready":
            raise WorkerError(f"A worker could not build its env: {detail}")


def _stop(pool: list[_Worker]) -> None:
    """Idle workers are asked to stop; busy ones (an interrupted run) are terminated at once."""
    for worker in pool:
        if worker.key is not None:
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


def _worker_main(connection: Connection, job: Job, make_env: EnvFactory, context: Any) -> None:
    """Build the env once, then run one job per key received; None or EOF stops."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        env = make_env()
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
        env.close()
