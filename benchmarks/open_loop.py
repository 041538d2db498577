"""How close each run's actions are to the expert's on held-out demonstrations, open loop: every step of every
episode of DATASET shown to each run's final student as recorded (no rollout), its first action compared with
the expert's label, both clipped to the action box the env executes (±1).

    python benchmarks/open_loop.py DATASET RUN [RUN…] [--early 10]

Prints a Markdown table: the mean squared error over all steps and over each episode's first EARLY steps, and
how often the student's actions sit at the box's edge (|a| ≥ 0.98) beside how often the expert's labels do.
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


def open_loop(dataset: DemoDataset, run: Path, early: int) -> dict:
    """The run's clipped first actions against the expert's clipped labels, over every episode of `dataset`."""
    policy = StudentPolicy.load(run)
    errors, first, at_edge = [], [], []
    start = 0
    for length in dataset.episode_lengths:
        batch = dataset.batch(torch.arange(start, start + length))
        start += length
        policy.reset()
        predicted = policy.chunk_batch({key: batch[key].numpy() for key in ("rgb", "proprio", "touch")
                                        if key in batch})[:, 0]
        squared = (np.clip(predicted, -1, 1) - np.clip(batch["action"].numpy(), -1, 1)) ** 2
        errors.append(squared.mean(1))
        first.append(squared[:early].mean(1))
        at_edge.append(np.abs(predicted) >= _EDGE)
    return {"run": str(run), "mse": float(np.concatenate(errors).mean()),
            "mse_early": float(np.concatenate(first).mean()), "at_edge": float(np.concatenate(at_edge).mean())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", type=Path, help="expert episodes no run trained on (dexvil collect)")
    parser.add_argument("runs", type=Path, nargs="+", help="run folders from `dexvil train`")
    parser.add_argument("--early", type=int, default=10, help="steps at each episode's start in the second column")
    args = parser.parse_args()
    torch.set_num_threads(1)
    dataset = DemoDataset(args.dataset, split="all")
    labels = dataset.batch(torch.arange(len(dataset)))["action"].numpy()
    print(f"{args.dataset}: {len(dataset.episode_lengths)} episodes, {len(dataset)} steps; the expert's labels "
          f"at the box's edge: {(np.abs(labels) >= 1).mean():.3f}\n")
    print(f"| run | mean squared error | first {args.early} steps | actions at the box's edge |")
    print("|---|---|---|---|")
    for run in args.runs:
        row = open_loop(dataset, run, args.early)
        print(f"| {run} | {row['mse']:.4f} | {row['mse_early']:.4f} | {row['at_edge']:.3f} |")


if __name__ == "__main__":
    main()
