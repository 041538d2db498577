"""Does batch-norm mind correlated batches? BC with the windows sampler vs i.i.d. batches, same minutes of training.

    python benchmarks/sampler_study.py [--task pen] [--episodes 80] [--size 64] [--minutes 6] \
        [--eval-episodes 100] [--samplers windows iid windows:4] [--epochs E] [--seed 0] [--out sampler_study]

Collects `--episodes` expert demonstrations once (resumable), then trains one
BC run per sampler (`windows:L` is the windows sampler with runs of L steps) for
`--minutes` of training (`--max-minutes`; the epoch that crosses it finishes) or
`--epochs` epochs, evaluates each on `--eval-episodes` held-out seeds (10000+)
with all cores, and prints one table: epochs, gradient steps, samples/s, final
train and validation NLL, held-out success with its 95% Wilson interval. Runs
resume: a rerun skips finished ones.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dexvil.algos.bc import TrainConfig, train_bc
from dexvil.execution.workers import available_cores
from dexvil.jobs.collect import CollectConfig, collect


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="pen")
    parser.add_argument("--episodes", type=int, default=80, help="expert demonstrations")
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--minutes", type=float, default=6.0, help="training minutes per run")
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--samplers", nargs="+", default=["windows", "iid"], help="iid, windows or windows:L")
    parser.add_argument("--epochs", type=int, help="train this many epochs instead of --minutes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("sampler_study"))
    args = parser.parse_args()
    workers = available_cores()
    dataset = args.out / f"{args.task}_{args.episodes}_{args.size}px.hdf5"
    report = collect(CollectConfig(task=args.task, episodes=args.episodes, out=dataset, size=args.size,
                                   workers=workers))
    rate = "n/a (collected earlier)" if report.source_success_rate is None else f"{report.source_success_rate:.2f}"
    print(f"{dataset}: {report.kept} demonstrations, expert success {rate}")
    rows = []
    for name in args.samplers:
        sampler, _, window = name.partition(":")
        budget = f"{args.epochs}epochs" if args.epochs else f"{args.minutes:g}min"
        run = args.out / f"bc_{sampler}{window}_{budget}_seed{args.seed}"
        summary = run / "result.json"
        if not summary.is_file():
            config = TrainConfig(epochs=args.epochs or 10_000, max_minutes=None if args.epochs else args.minutes,
                                 sampler=sampler, window=int(window or TrainConfig.window), seed=args.seed,
                                 eval_episodes=args.eval_episodes, eval_workers=workers)
            result = train_bc(dataset=dataset, out=run, config=config, resume=(run / "config.json").is_file())
            summary.write_text(json.dumps({
                "sampler": name, "epochs": result.epochs, "steps": result.steps,
                "train_seconds": result.train_seconds, "train_loss": result.train_loss,
                "valid_loss": result.valid_loss, "success_rate": result.success_rate,
                "success_ci95": result.success_ci95, "eval_episodes": result.eval_episodes}, indent=2) + "\n")
        rows.append(json.loads(summary.read_text()))
    length = f"{args.epochs} epochs" if args.epochs else f"{args.minutes:g} min of training"
    print(f"\n{args.task}, {report.kept} demonstrations at {args.size}², {length} each, "
          f"{args.eval_episodes} held-out episodes\n")
    print("| sampler | epochs | gradient steps | samples/s | train NLL | valid NLL | success (95% CI) |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for row in rows:
        low, high = row["success_ci95"]
        samples_per_s = row["steps"] * TrainConfig.batch_size / row["train_seconds"]
        print(f"| {row['sampler']} | {row['epochs']} | {row['steps']} | {samples_per_s:.0f} | {row['train_loss']:.3f} "
              f"| {row['valid_loss']:.3f} | {row['success_rate']:.2f} ({low:.2f}-{high:.2f}) |")


if __name__ == "__main__":
    main()
