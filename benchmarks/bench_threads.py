"""Training runs that share a machine: each with a thread per core, or with its share of the cores.

    python benchmarks/bench_threads.py [--runs 2] [--episodes 6] [--size 64] [--epochs 3] [--repeats 2]

A sweep on Ray runs several training tasks on one node, each granted a few CPUs; Ray says how many in
$OMP_NUM_THREADS, and dexvil's training takes that many threads (`compute_threads`). Without it each run
would take a thread per core of the node. This starts `--runs` `dexvil train` processes at once on the
same door dataset, first with $OMP_NUM_THREADS unset (every core each), then set to cores ÷ runs (the
share Ray grants), alternating `--repeats` times, and prints the median time per gradient step over the
runs' epochs (after the first), with one run alone as the reference. Ratios are within this run.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from dexvil.execution.workers import available_cores
from dexvil.jobs.collect import CollectConfig, collect


def _ms_per_step(run: Path) -> list[float]:
    """Each epoch's training time per gradient step after the first epoch (warm-up), in ms."""
    lines = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    return [1e3 * (b["train_seconds"] - a["train_seconds"]) / (b["step"] - a["step"]) for a, b in zip(lines, lines[1:])]


def _train_together(dataset: Path, folder: Path, runs: int, epochs: int, threads: int | None) -> list[float]:
    """Start `runs` trainings at once (threads: $OMP_NUM_THREADS, None for unset); their epochs' ms per step."""
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"} | {"TQDM_DISABLE": "1"}
    if threads is not None:
        env["OMP_NUM_THREADS"] = str(threads)
    outs = [folder / f"run{index}" for index in range(runs)]
    processes = [subprocess.Popen([sys.executable, "-m", "dexvil", "train", "--dataset", str(dataset), "--out",
                                   str(out), "--epochs", str(epochs), "--batch-size", "64", "--eval-episodes", "0"],
                                  env=env, stdout=subprocess.DEVNULL) for out in outs]
    if any(process.wait() for process in processes):
        raise SystemExit("A training run failed; its error is above.")
    return [ms for out in outs for ms in _ms_per_step(out)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=2, help="trainings at once")
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    cores = available_cores()
    share = max(1, cores // args.runs)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        dataset = folder / "door.hdf5"
        collect(CollectConfig(task="door", episodes=args.episodes, out=dataset, size=args.size,
                              workers=min(2, cores)), progress=False)
        measured: dict[str, list[float]] = {"alone, every core": [], f"{args.runs} at once, every core each": [],
                                            f"{args.runs} at once, {share} thread(s) each": []}
        for repeat in range(args.repeats):
            settings = [(1, None), (args.runs, None), (args.runs, share)]
            for index, (times, (runs, threads)) in enumerate(zip(measured.values(), settings, strict=True)):
                times += _train_together(dataset, folder / f"{repeat}-{index}", runs, args.epochs, threads)
    print(f"\nBC on {args.episodes} door episodes at {args.size}², batch 64, {cores} cores, "
          f"median of epochs 2-{args.epochs} over the runs and {args.repeats} repeats")
    alone = statistics.median(measured["alone, every core"])
    print(f"{'runs':<32} {'ms/step':>9} {'÷ alone':>8}")
    for name, times in measured.items():
        print(f"{name:<32} {statistics.median(times):>9.1f} {statistics.median(times) / alone:>8.2f}")


if __name__ == "__main__":
    main()
