"""How close each run's actions are to the expert's on held-out demonstrations, open loop: every step of every
episode of DATASET shown to each run's final student as recorded (no rollout), its first action compared with
the expert's label, both clipped to the action box the env executes (±1).

    python benchmarks/open_loop.py DATASET RUN [RUN…] [--early 10] [--train TRAIN] [--by-step 5]

Prints a Markdown table: the mean squared error over all steps and over each episode's first EARLY steps, how
often the student's actions sit at the box's edge (|a| ≥ 0.98) beside how often the expert's labels do, and with
TRAIN (the runs' training demonstrations) how far each action is from the nearest action of TRAIN (root mean
square per action dimension), beside the same distance for DATASET's own labels: a student whose actions are much
nearer to the training actions than the new episodes' labels are replays its demonstrations rather than
following the new episode (the action memorisation of He et al., 2025, for diffusion policies). --by-step N adds
the error at each of the first N steps (averaged over episodes): t = 0, where nothing has moved yet, is where
pen's diffusion policy fails.
A diagnosis beside closed-loop success, not a substitute for it: collect DATASET from seeds no run trained on
(`dexvil collect --seed 5000 …`, within the training range the protocol allows for collection). A policy class
that samples (diffusion) draws from its generator reset per episode, as when it acts.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from dexvil.data.dataset import DemoDataset
from dexvil.networks.policy import StudentPolicy

_EDGE = 0.98


def nearest_distance(actions: np.ndarray, train: np.ndarray) -> float:
    """The mean over `actions` (N, A) of the distance to the nearest row of `train` (M, A), RMS per dimension."""
    distances = torch.cdist(torch.as_tensor(actions), torch.as_tensor(train)) / np.sqrt(train.shape[1])
    return float(distances.min(1).values.mean())


def clipped_labels(dataset: DemoDataset) -> np.ndarray:
    return np.clip(dataset.batch(torch.arange(len(dataset)))["action"].numpy(), -1, 1)


def open_loop(dataset: DemoDataset, run: Path, early: int, train: np.ndarray | None = None) -> dict:
    """The run's clipped first actions against the expert's clipped labels, over every episode of `dataset`, and
    at each of its first `early` steps (and their distance to the nearest of the clipped `train` actions)."""
    policy = StudentPolicy.load(run)
    errors, at_edge, acted = [], [], []
    start = 0
    for length in dataset.episode_lengths:
        batch = dataset.batch(torch.arange(start, start + length))
        start += length
        policy.reset()
        predicted = policy.chunk_batch({key: batch[key].numpy() for key in ("rgb", "proprio", "touch")
                                        if key in batch})[:, 0]
        clipped = np.clip(predicted, -1, 1)
        errors.append(((clipped - np.clip(batch["action"].numpy(), -1, 1)) ** 2).mean(1))
        at_edge.append(np.abs(predicted) >= _EDGE)
        acted.append(clipped)
    by_step = np.mean([episode[:early] for episode in errors], axis=0)
    return {"run": str(run), "mse": float(np.concatenate(errors).mean()), "by_step": by_step.tolist(),
            "at_edge": float(np.concatenate(at_edge).mean()),
            "to_train": None if train is None else nearest_distance(np.concatenate(acted), train)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", type=Path, help="expert episodes no run trained on (dexvil collect)")
    parser.add_argument("runs", type=Path, nargs="+", help="run folders from `dexvil train`")
    parser.add_argument("--early", type=int, default=10, help="steps at each episode's start in the second column")
    parser.add_argument("--train", type=Path, help="the runs' training demonstrations: adds a column")
    parser.add_argument("--by-step", type=int, default=0, help="adds the error at each of the first N steps")
    args = parser.parse_args()
    torch.set_num_threads(1)
    dataset = DemoDataset(args.dataset, split="all")
    labels = dataset.batch(torch.arange(len(dataset)))["action"].numpy()
    train = clipped_labels(DemoDataset(args.train, split="all")) if args.train else None
    nearest = "" if train is None else (f"; their distance to the nearest training action: "
                                        f"{nearest_distance(np.clip(labels, -1, 1), train):.3f}")
    print(f"{args.dataset}: {len(dataset.episode_lengths)} episodes, {len(dataset)} steps; the expert's labels "
          f"at the box's edge: {(np.abs(labels) >= 1).mean():.3f}{nearest}\n")
    extra = ("", "") if train is None else (" distance to the nearest training action |", "---|")
    if args.by_step:
        extra = (extra[0] + f" error at t = 0 … {args.by_step - 1} |", extra[1] + "---|")
    print(f"| run | mean squared error | first {args.early} steps | actions at the box's edge |{extra[0]}")
    print(f"|---|---|---|---|{extra[1]}")
    for run in args.runs:
        row = open_loop(dataset, run, max(args.early, args.by_step), train)
        early = float(np.mean(row["by_step"][: args.early]))
        to_train = "" if train is None else f" {row['to_train']:.3f} |"
        if args.by_step:
            to_train += " " + " / ".join(f"{e:.3f}" for e in row["by_step"][: args.by_step]) + " |"
        print(f"| {run} | {row['mse']:.4f} | {early:.4f} | {row['at_edge']:.3f} |{to_train}")


if __name__ == "__main__":
    main()
