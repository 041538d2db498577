"""The training loop against its own step: does `dexvil train bc` train as fast as one gradient step allows?

    python benchmarks/bench_loop.py [--episodes 60] [--size 64] [--epochs 2] [--repeats 3] [--steps 30] \
        [--samplers windows iid] [--data bench_loop_data]

Collects `--episodes` door expert demonstrations once (reused from --data), then, in one process and
alternating `--repeats` times for each sampler:

- **loop**: `train_bc` for `--epochs` epochs with the paper's defaults and no evaluation; its rate is the
  samples it trained on over the trainer's own `train_seconds` (metrics.jsonl's figure);
- **step**: the same run's pieces with nothing around them: the sampler's batches, `DemoDataset.frame_batch`,
  the augmentation, the policy's `training_loss`, backward and Adam, timed step by step after 2 warm-up steps;
  the median step's rate, and the mean over every step (warm-up included, as an epoch sees them).

`loop / step` is the share of the step's rate the loop keeps (the target: ≥ 0.90). The machine is shared, so
every figure comes from this run and only the ratios travel.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import torch

from dexvil.algos import compose
from dexvil.algos.bc import train_bc
from dexvil.algos.configs import BCConfig
from dexvil.core.config import PolicyOptions, TrainConfig
from dexvil.data.dataset import DemoDataset, sample_order
from dexvil.execution.memory import keep_freed_memory
from dexvil.execution.workers import available_cores
from dexvil.jobs.collect import CollectConfig, collect
from dexvil.networks.augment import augment_batch
from dexvil.networks.policy import build_model


def loop_rate(data: DemoDataset, config: TrainConfig) -> float:
    """Samples per second of `train_bc`'s own training time on `data`'s file, in a fresh run folder (an epoch
    visits each training sample once, with either sampler)."""
    with tempfile.TemporaryDirectory() as tmp:
        result = train_bc(dataset=data.path, out=Path(tmp) / "run", config=config, progress=False)
    return len(data) * result.epochs / result.train_seconds


def step_rates(data: DemoDataset, config: TrainConfig, steps: int) -> tuple[float, float]:
    """(median, mean) samples per second of one gradient step as the loop takes it, over `steps` batches."""
    run = compose("bc", BCConfig(dataset=str(data.path)), PolicyOptions(), config)
    torch.manual_seed(config.seed)
    model = build_model(run.model)
    model.set_stats(data.stats)
    model = model.to(memory_format=torch.channels_last).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    order = sample_order(data, config.sampler, config.window, torch.Generator().manual_seed(config.seed))
    augmenting = torch.Generator().manual_seed(config.seed)
    times = []
    for index in range(steps + 2):
        start = time.perf_counter()
        indices = order[index * config.batch_size : (index + 1) * config.batch_size]
        loss = model.training_loss(augment_batch(data.frame_batch(indices, model.horizon), config.augment, augmenting))
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        loss.item()
        times.append(time.perf_counter() - start)
    return config.batch_size / statistics.median(times[2:]), config.batch_size / statistics.mean(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=60, help="door expert demonstrations")
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--epochs", type=int, default=2, help="epochs of each loop run")
    parser.add_argument("--repeats", type=int, default=3, help="alternating loop and step measurements")
    parser.add_argument("--steps", type=int, default=30, help="timed steps of each step measurement")
    parser.add_argument("--samplers", nargs="+", default=["windows", "iid"])
    parser.add_argument("--data", type=Path, default=Path("bench_loop_data"))
    args = parser.parse_args()
    dataset = args.data / f"door_{args.episodes}_{args.size}px.hdf5"
    collect(CollectConfig(task="door", episodes=args.episodes, out=dataset, size=args.size, workers=available_cores()),
            progress=False)
    keep_freed_memory()  # as the loop does, before either is timed
    student = compose("bc", BCConfig(dataset=str(dataset)), PolicyOptions(), TrainConfig())
    data = DemoDataset(dataset, frames=student.model.frames, split="train", camera=student.env.camera,
                       touch=student.env.touch)  # the training split, read once, as the loop reads it
    torch.set_num_threads(available_cores())
    rows = []
    for sampler in args.samplers:
        config = TrainConfig(epochs=args.epochs, sampler=sampler)
        loops, medians, means = [], [], []
        for _ in range(args.repeats):
            loops.append(loop_rate(data, config))
            median, mean = step_rates(data, config, args.steps)
            medians.append(median)
            means.append(mean)
            print(f"{sampler}: loop {loops[-1]:.0f}, step median {median:.0f}, step mean {mean:.0f} samples/s",
                  flush=True)
        rows.append((sampler, statistics.median(loops), statistics.median(medians), statistics.median(means)))
    print(f"\n## loop vs step (door, {args.episodes} demonstrations at {args.size}², batch {TrainConfig.batch_size}, "
          f"{available_cores()} threads, {args.epochs} epochs a loop run; medians of {args.repeats} alternating runs)\n")
    print("| sampler | loop samples/s | step samples/s (median step) | loop / step | step samples/s (mean step) "
          "| loop / mean step |")
    print("|---|---:|---:|---:|---:|---:|")
    for sampler, loop, median, mean in rows:
        print(f"| {sampler} | {loop:.0f} | {median:.0f} | {loop / median:.2f} | {mean:.0f} | {loop / mean:.2f} |")


if __name__ == "__main__":
    main()
