"""The run lifecycle every algorithm shares, written once: the resume check, the time limit, when and how the
student is evaluated (success, interval, video), the checkpoint and metrics line after each epoch (or PPO
iteration), the one Ctrl-C sentence, and the `TrainResult`.

An algorithm keeps only what differs: how it takes its steps, and what its trainer state holds.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch

from dexvil.algos import TrainResult
from dexvil.core.config import CheckpointError, RunConfig, RunSettings, read_run_config, write_run_config
from dexvil.core.shifts import parse_factors
from dexvil.data.metrics import METRICS, MetricsLog, clear_metrics, last_record
from dexvil.jobs.evaluate import evaluate_student, student_video
from dexvil.networks.policy import save_checkpoint


def open_run(out: Path, run: RunConfig, resume: bool, *, keep_student: bool = True) -> RunConfig:
    """The run config to train `run` with in `out`, written there; a new run's metrics start empty.

    A new run needs an empty `out`; a resumed one needs a run there, trained on the same dataset. On resume
    the folder's own student (model, env) is kept with `run`'s trainer settings and algorithm options
    (DAgger's rounds grow; a DAgger run adopts a BC run's folder); `keep_student=False` refuses a resume whose
    student differs instead (visual RL's networks are PPO's, which a changed model cannot load).
    """
    out = Path(out)
    exists = (out / "config.json").exists()
    if exists and not resume:
        raise CheckpointError(f"{out} already holds a run: pass --resume to continue it, or choose another --out.")
    if not exists and resume:
        raise CheckpointError(f"{out} has no run to resume: drop --resume to start one.")
    if resume:
        stored = read_run_config(out)
        if stored.dataset_env_args != run.dataset_env_args:
            raise CheckpointError(f"{out} was trained on a dataset with {stored.dataset_env_args}, but this one has "
                                  f"{run.dataset_env_args}: resume with the run's own dataset, or train a new run.")
        if not keep_student and (stored.model, stored.env) != (run.model, run.env):
            raise CheckpointError(f"{out} was trained with other model or env options: resume it with its own "
                                  "options, or choose another --out.")
        run = replace(stored, train=run.train, algo=run.algo, algo_config=run.algo_config)
    write_run_config(out, run)  # a resumed run's too: config.json holds the trainer settings it ends with
    if not resume:
        clear_metrics(out)
    return run


class Lifecycle:
    """One run's epochs (or PPO iterations) as the trainer sees them from outside its steps.

    `unit` names a position in the Ctrl-C sentence ("epoch", "PPO iteration"). Ranks other than the main one
    of a DDP group make a Lifecycle with `main=False`: they neither evaluate, log nor checkpoint.
    """

    def __init__(self, out: Path, run: RunConfig, settings: RunSettings, *, unit: str = "epoch",
                 main: bool = True, progress: bool = True) -> None:
        self.out, self.run, self.settings, self.unit = Path(out), run, settings, unit
        self.progress = progress and main
        self.log = MetricsLog(self.out, tensorboard=settings.tensorboard) if main else None

    def out_of_time(self, train_seconds: float) -> bool:
        """Whether `max_minutes` of training have passed."""
        return bool(self.settings.max_minutes and train_seconds >= 60 * self.settings.max_minutes)

    def evaluates(self, epoch: int, final: bool) -> bool:
        """Whether the student is rolled out after `epoch`: every `eval_every`, and after the last."""
        every = self.settings.eval_every
        return bool(self.settings.eval_episodes) and ((every and epoch % every == 0) or final)

    def evaluate(self, model: torch.nn.Module, samples: int) -> dict[str, Any]:
        """The student's success on the held-out seeds (with its interval, episodes and seconds), and on the same
        seeds under `eval_shift` where the run asks; its video in TensorBoard at `samples` where the run logs one."""
        start = time.perf_counter()
        settings = self.settings
        summary = evaluate_student(model, self.run.env, settings.eval_episodes, settings.eval_seed,
                                   settings.eval_workers, progress=self.progress)
        record = {"success_rate": summary.success_rate, "success_ci95": summary.success_ci95,
                  "eval_episodes": summary.episodes}
        if settings.eval_shift:
            shifted_env = replace(self.run.env, shift=parse_factors(settings.eval_shift),
                                  shift_level=settings.eval_shift_level)
            shifted = evaluate_student(model, shifted_env, settings.eval_episodes, settings.eval_seed,
                                       settings.eval_workers, progress=self.progress)
            record |= {"shifted_success_rate": shifted.success_rate, "shifted_success_ci95": shifted.success_ci95}
        if self.log is not None and self.log.wants_video:
            self.log.add_video("eval_video", student_video(model, self.run.env, settings.eval_seed), samples)
        return {**record, "eval_seconds": time.perf_counter() - start}

    def end_epoch(self, model: torch.nn.Module, optimizer: torch.optim.Optimizer | None, trainer: dict,
                  record: dict[str, Any]) -> None:
        """The checkpoint (model, optimizer, trainer state) and the metrics line of a finished epoch."""
        save_checkpoint(self.out, model, optimizer, trainer)
        if self.log is not None:
            self.log.append(record)

    @contextlib.contextmanager
    def running(self, position: Callable[[], int], *closing: Callable[[], Any]) -> Iterator[None]:
        """The run's loop: Ctrl-C becomes one sentence naming the last checkpoint (`position()`: the last finished
        epoch) and how to continue; the log and `closing` callables are closed however the loop ends."""
        try:
            yield
        except KeyboardInterrupt:
            raise KeyboardInterrupt(f"interrupted: the last checkpoint ({self.unit} {position()}) is in {self.out}; "
                                    "rerun with --resume to continue.") from None
        finally:
            for close in closing:
                close()
            if self.log is not None:
                self.log.close()

    def result(self, last: dict[str, Any], *, epochs: int, steps: int, train_seconds: float,
               **details: Any) -> TrainResult:
        """The run's `TrainResult` from its last metrics line (read back from the folder if this process
        trained no epoch, e.g. a resumed run that had already finished)."""
        last = last or last_record(self.out / METRICS)
        train_loss = last.get("train_loss")
        return TrainResult(run=self.out, epochs=epochs, steps=steps,
                           train_loss=math.nan if train_loss is None else train_loss,
                           valid_loss=last.get("valid_loss"), success_rate=last.get("success_rate"),
                           success_ci95=last.get("success_ci95"), eval_episodes=last.get("eval_episodes", 0),
                           shifted_success_rate=last.get("shifted_success_rate"), train_seconds=train_seconds,
                           **details)
