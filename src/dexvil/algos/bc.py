"""Behaviour cloning of the visuomotor policy on a demonstration dataset.

Batches are gathered from the in-memory (or device-resident) uint8 dataset by
index, no DataLoader. By default an epoch visits runs of `window` consecutive
steps of one episode (`sampler="windows"`), so that a batch's frame stacks
share frames and late fusion encodes each distinct frame once (not once per stack
it is in); `sampler="iid"` draws samples independently.
Every epoch ends with a validation loss, a checkpoint and a line of
metrics.jsonl; every `eval_every` epochs the student is rolled out on held-out
seeds in parallel workers. `resume=True` continues from the checkpoint.
"""

from __future__ import annotations

import contextlib
import copy
import math
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from tqdm import tqdm

from dexvil.algos import TrainResult, algorithm_options, compose
from dexvil.algos.configs import BCConfig
from dexvil.algos.lifecycle import Lifecycle, open_run
from dexvil.core.choices import Augment, LrSchedule, Precision
from dexvil.core.choices import check as check_choice
from dexvil.core.config import PolicyOptions, RunConfig, TrainConfig, from_fields, read_run_config
from dexvil.core.errors import ConfigError, DexvilError
from dexvil.data.dataset import DemoDataset, check_sampler, sample_order
from dexvil.data.hdf5 import DatasetError, episode_lengths, open_hdf5
from dexvil.execution.devices import resolve_device
from dexvil.execution.distributed import join_group
from dexvil.execution.memory import keep_freed_memory
from dexvil.execution.workers import compute_threads
from dexvil.networks.augment import augment_batch
from dexvil.networks.policy import build_model, has_checkpoint, load_encoder, load_model, load_training_state


class TrainingDiverged(DexvilError):
    """The loss stopped being finite."""


def train_bc(
    *,
    dataset: Path,
    out: Path,
    options: PolicyOptions | None = None,
    config: TrainConfig | None = None,
    resume: bool = False,
    progress: bool = True,
    on_epoch: Callable[[dict], None] | None = None,
    clock: Callable[[], float] = time.perf_counter,
) -> TrainResult:
    """Train (or resume) a BC run in `out` on `dataset`; returns the final metrics.

    `options` (what the student sees) and `config` (the trainer) default to the paper's. `on_epoch`
    receives each epoch's metrics (on rank 0); `clock` (seconds) measures training time, which
    `max_minutes` bounds.
    """
    run = compose("bc", BCConfig(dataset=str(dataset)), options or PolicyOptions(), config or TrainConfig())
    return fit(run, Path(dataset), out, resume=resume, progress=progress, on_epoch=on_epoch, clock=clock)


def train(run: RunConfig, out: Path, *, resume: bool = False, progress: bool = True) -> TrainResult:
    """The registered `bc` algorithm: `run` composed from a `BCConfig` and a `TrainConfig`."""
    return fit(run, Path(algorithm_options(run).dataset), out, resume=resume, progress=progress)


def fit(
    run: RunConfig,
    dataset: Path,
    out: Path,
    *,
    resume: bool = False,
    progress: bool = True,
    on_epoch: Callable[[dict], None] | None = None,
    clock: Callable[[], float] = time.perf_counter,
    schedule_from: int = 0,
) -> TrainResult:
    """Behaviour cloning of `run`'s student on `dataset` (BC, and every DAgger round), written to `out`; the
    learning-rate schedule runs from epoch `schedule_from` (a DAgger round's first) to the last."""
    config = from_fields(TrainConfig, run.train)
    _check(config)
    out = Path(out)
    device, group = _device_and_group(config)
    with open_hdf5(dataset) as file:
        check_sampler(config.sampler, config.window, episode_lengths(file, "train" if config.hold_out else "all"),
                      dataset)
    run_config = open_run(out, run, resume) if group.is_main else None
    group.barrier()  # the other ranks read the run config rank 0 checked and wrote
    if run_config is None:
        run_config = replace(read_run_config(out), train=run.train)
    train_data = DemoDataset(dataset, frames=run_config.model.frames, split="train" if config.hold_out else "all",
                             camera=run_config.env.camera, touch=run_config.env.touch, device=device)
    valid_data = _optional_split(dataset, run_config, device) if config.hold_out else None
    model, optimizer, trainer = _model_and_optimizer(out, run_config, config, train_data, device, resume)
    average = _weight_average(model, config, trainer)
    acting = model if average is None else average.model
    objective = _Objective(model)
    objective = DistributedDataParallel(objective) if group.world > 1 else objective
    objective = torch.compile(objective) if config.compile else objective
    autocast = _autocast(device, config.precision)
    life = Lifecycle(out, run_config, config, main=group.is_main, progress=progress)
    epoch, step, train_seconds = trainer["epoch"], trainer["step"], trainer["train_seconds"]
    last: dict = {}
    with life.running(lambda: epoch):
        while epoch < config.epochs and not life.out_of_time(train_seconds):
            start = clock()
            losses, lr = _train_epoch(objective, model, optimizer, average, train_data, config, group, autocast,
                                      epoch, step, schedule_from, out, life.progress)
            step += len(losses)
            train_seconds += clock() - start
            epoch += 1
            train_seconds = group.mean(train_seconds)  # every rank stops after the same epoch
            last = {"epoch": epoch, "step": step, "samples": step * config.batch_size,
                    "train_loss": group.mean(float(np.mean(losses))), "train_seconds": train_seconds, "lr": lr}
            if not group.is_main:
                group.barrier()  # rank 0 validates, evaluates and writes the checkpoint
                continue
            last["valid_loss"] = _valid_loss(acting, valid_data, config, autocast)
            if life.evaluates(epoch, final=epoch >= config.epochs or life.out_of_time(train_seconds)):
                last |= life.evaluate(acting, last["samples"])
            state = {"epoch": epoch, "step": step, "train_seconds": train_seconds, "rng": torch.get_rng_state()}
            if average is not None:  # the checkpoint's weights are the average; resuming needs the trained ones
                state["trained_weights"] = {k: v.detach().cpu() for k, v in model.state_dict().items()}
            life.end_epoch(acting, optimizer, state, last)
            if on_epoch is not None:
                on_epoch(last)
            if life.progress:
                tqdm.write(_describe(last, config.epochs))
            group.barrier()
    return life.result(last, epochs=epoch, steps=step, train_seconds=train_seconds)


def _device_and_group(config: TrainConfig) -> tuple[torch.device, Any]:
    """The device this process trains on and its DDP group (a group of one without DDP)."""
    device = resolve_device(config.device)
    group = join_group(device)
    if group.world > 1 and device.type == "cuda":
        device = torch.device("cuda", group.local_rank)
    if config.batch_size % group.world:
        raise ConfigError(f"--batch-size {config.batch_size} must be a multiple of the {group.world} DDP processes.")
    if device.type == "cpu":
        torch.set_num_threads(max(1, compute_threads() // group.world))
        keep_freed_memory()  # no page faults for every step's activations
    return device, group


def _model_and_optimizer(out: Path, run_config: RunConfig, config: TrainConfig, train_data: DemoDataset,
                         device: torch.device, resume: bool) -> tuple[torch.nn.Module, torch.optim.Optimizer, dict]:
    """The student and its Adam, from the checkpoint when resuming (with the RNG state), else new."""
    torch.manual_seed(config.seed)
    if resume and has_checkpoint(out):
        _, model = load_model(out, device)
        optimizer_state, trainer = load_training_state(out)
    else:  # a new run, or one interrupted before its first checkpoint: start at epoch 0
        model = build_model(run_config.model).to(device)
        model.set_stats(train_data.stats)
        if config.init_encoder:
            load_encoder(model, Path(config.init_encoder))
        optimizer_state, trainer = None, {"epoch": 0, "step": 0, "train_seconds": 0.0}
    model = model.to(memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    if optimizer_state is not None:
        optimizer.load_state_dict(optimizer_state)
        torch.set_rng_state(trainer["rng"])
    return model, optimizer, trainer


class _WeightAverage:
    """An exponential moving average of a model's weights (its buffers copied), warmed up over the first steps."""

    def __init__(self, model: torch.nn.Module, decay: float) -> None:
        self.decay = decay
        self.model = copy.deepcopy(model).requires_grad_(False)

    @torch.no_grad()
    def update(self, model: torch.nn.Module, step: int) -> None:
        decay = min(self.decay, (1 + step) / (10 + step))
        torch._foreach_lerp_(list(self.model.parameters()), list(model.parameters()), 1.0 - decay)
        for averaged, trained in zip(self.model.buffers(), model.buffers(), strict=True):
            averaged.copy_(trained)


def _weight_average(model: torch.nn.Module, config: TrainConfig, trainer: dict) -> _WeightAverage | None:
    """With `config.ema`, the average of `model`'s weights: a resumed run's checkpoint holds the average and its
    trainer state the trained weights, which `model` takes back."""
    if not config.ema:
        return None
    average = _WeightAverage(model, config.ema)
    trained = trainer.pop("trained_weights", None)
    if trained is not None:
        model.load_state_dict(trained)
    return average


class _Objective(torch.nn.Module):
    """The policy's training loss as a module's forward, so that DDP and torch.compile wrap it whole."""

    def __init__(self, policy: torch.nn.Module) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.policy.training_loss(batch)


def _train_epoch(objective, model, optimizer, average: _WeightAverage | None, train_data: DemoDataset,
                 config: TrainConfig, group, autocast, epoch: int, step: int, schedule_from: int, out: Path,
                 show: bool) -> tuple[list[float], float]:
    """One epoch's gradient steps; returns each step's loss and the last learning rate."""
    model.train()
    # Seeded per epoch, so a resumed run takes the batches an uninterrupted one would (the same on every rank).
    order = sample_order(train_data, config.sampler, config.window, torch.Generator().manual_seed(config.seed + epoch))
    augmenting = torch.Generator().manual_seed(config.seed + epoch + 7919 * (group.rank + 1))
    # Each rank takes its contiguous share of each global batch (a last batch too small to share is dropped).
    batches = [order[i : i + config.batch_size].tensor_split(group.world)[group.rank]
               for i in range(0, len(order), config.batch_size) if len(order) - i >= group.world]
    losses: list[float] = []
    lr = config.lr
    bar = tqdm(batches, desc=f"epoch {epoch + 1}/{config.epochs}", unit="batch", disable=not show,
               dynamic_ncols=True, leave=False)
    for index, indices in enumerate(bar):
        lr = scheduled_lr(config, epoch + index / len(batches), schedule_from)
        for param_group in optimizer.param_groups:
            param_group["lr"] = lr
        batch = augment_batch(train_data.frame_batch(indices, model.horizon), config.augment, augmenting)
        with autocast():
            loss = objective(batch)
        if not torch.isfinite(loss):
            raise TrainingDiverged(
                f"The loss became {loss.item()} at epoch {epoch + 1}, step {step + index}; the last checkpoint "
                f"(epoch {epoch}) in {out} is intact. Lower --lr, or check the dataset with `dexvil dataset info`."
            )
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if average is not None:
            average.update(model, step + index)
        losses.append(loss.item())
        bar.set_postfix(loss=f"{losses[-1]:.3f}")
    bar.close()
    return losses, lr


def scheduled_lr(config: TrainConfig, epochs_done: float, start: int = 0) -> float:
    """The learning rate after `epochs_done` (fractional) epochs, of a schedule from epoch `start` to the last:
    a function of the position alone, so a resumed run continues it with no scheduler state to save."""
    if config.lr_schedule == "constant":
        return config.lr
    return 0.5 * config.lr * (1 + math.cos(math.pi * (epochs_done - start) / (config.epochs - start)))


@torch.no_grad()
def _valid_loss(model: torch.nn.Module, data: DemoDataset | None, config: TrainConfig, autocast) -> float | None:
    if data is None:
        return None
    model.eval()
    total, count = 0.0, 0
    for start in range(0, len(data), 4 * config.batch_size):
        indices = torch.arange(start, min(start + 4 * config.batch_size, len(data)))
        batch = data.frame_batch(indices, model.horizon)
        with autocast():
            total += model.training_loss(batch).item() * len(indices)
        count += len(indices)
    return total / count


def _optional_split(dataset: Path, run_config: RunConfig, device: torch.device) -> DemoDataset | None:
    try:
        return DemoDataset(dataset, frames=run_config.model.frames, split="valid", camera=run_config.env.camera,
                           touch=run_config.env.touch, device=device)
    except DatasetError:
        return None  # fewer than 10 episodes: no validation split


def _autocast(device: torch.device, precision: str):
    use_bf16 = precision == "bf16" or (precision == "auto" and device.type == "cuda")
    if not use_bf16:
        return contextlib.nullcontext
    return lambda: torch.autocast(device.type, dtype=torch.bfloat16)


def _describe(metrics: dict, epochs: int) -> str:
    text = f"epoch {metrics['epoch']}/{epochs}: train loss {metrics['train_loss']:.3f}"
    if metrics.get("valid_loss") is not None:
        text += f", valid loss {metrics['valid_loss']:.3f}"
    if "success_rate" in metrics:
        text += f", success {metrics['success_rate']:.2f}"
    return text + f" ({metrics['train_seconds']:.0f} s of training)"


def _check(config: TrainConfig) -> None:
    check_choice(Augment, config.augment, "augmentation")
    check_choice(LrSchedule, config.lr_schedule, "learning-rate schedule")
    check_choice(Precision, config.precision, "precision")
    if config.epochs < 1 or config.batch_size < 1 or not config.lr > 0:
        raise ConfigError("epochs and batch size must be at least 1, and the learning rate positive.")
    if not 0.0 <= config.ema < 1.0:
        raise ConfigError(f"--ema {config.ema} is not a decay: give one in [0, 1) (0: no weight average).")
