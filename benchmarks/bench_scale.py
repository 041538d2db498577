"""Scale-out overheads: collection on the local process pool vs Ray actors, and DDP vs one training process.

    python benchmarks/bench_scale.py [--task door] [--size 64] [--episodes 6] [--workers 1 2]
        [--train-epochs 2] [--ddp 2] [--device cpu]

Part 1 collects the same expert episodes with each executor and worker count
(local Ray instance started once, outside the timings) and prints rendered
steps/s and Ray's ratio to the local pool. Part 2 trains BC on that dataset in
one process and with `--ddp` processes (gloo on CPU, NCCL on GPUs) with the same
global batch, and prints the time per gradient step (median epoch) and the loss
after the last epoch. On a GPU machine: `--workers 1 4 8 --device cuda`.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from dexvil.cli.commands import main as dexvil
from dexvil.jobs.collect import CollectConfig, collect


def collection(task: str, size: int, episodes: int, workers: list[int], folder: Path) -> list[dict]:
    import ray

    from dexvil.execution.ray_workers import ensure_ray

    ensure_ray()  # Ray's start-up is a one-off cost, not part of the per-run figure
    rows = []
    for count in workers:
        for executor in ("local", "ray"):
            out = folder / f"{executor}_{count}.hdf5"
            os.environ["DEXVIL_EXECUTOR"] = executor
            start = time.perf_counter()
            report = collect(CollectConfig(task=task, episodes=episodes, out=out, size=size, workers=count),
                             progress=False)
            wall = time.perf_counter() - start
            rows.append({"executor": executor, "workers": count, "steps_per_s": report.frames_now / wall,
                         "wall_s": wall})
    os.environ.pop("DEXVIL_EXECUTOR")
    ray.shutdown()
    return rows


def training(dataset: Path, epochs: int, processes: int, device: str, folder: Path) -> list[dict]:
    rows = []
    for count in (1, processes):
        out = folder / f"train_{count}"
        argv = ["train", "--dataset", str(dataset), "--out", str(out), "--epochs", str(epochs), "--batch-size", "128",
                "--device", device]
        start = time.perf_counter()
        assert dexvil(argv + (["--ddp", str(count)] if count > 1 else [])) == 0
        wall = time.perf_counter() - start
        lines = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
        per_epoch = [b["train_seconds"] - a["train_seconds"] for a, b in zip([{"train_seconds": 0.0}] + lines, lines)]
        steps = lines[0]["step"]
        rows.append({"processes": count, "ms_per_step": 1e3 * statistics.median(per_epoch) / steps,
                     "final_loss": lines[-1]["train_loss"], "wall_s": wall})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="door")
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--train-epochs", type=int, default=2)
    parser.add_argument("--ddp", type=int, default=2)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        rows = collection(args.task, args.size, args.episodes, args.workers, folder)
        print(f"\ncollection: {args.task}, {args.episodes} expert episodes at {args.size}², one run each")
        print(f"{'executor':<9} {'workers':>7} {'steps/s':>9} {'wall s':>8} {'ray/local':>10}")
        local = {r["workers"]: r["steps_per_s"] for r in rows if r["executor"] == "local"}
        for r in rows:
            ratio = r["steps_per_s"] / local[r["workers"]]
            print(f"{r['executor']:<9} {r['workers']:>7} {r['steps_per_s']:>9.1f} {r['wall_s']:>8.1f} {ratio:>10.2f}")
        dataset = folder / f"local_{args.workers[-1]}.hdf5"
        rows = training(dataset, args.train_epochs, args.ddp, args.device, folder)
        print(f"\nBC training on that dataset, global batch 128, {args.train_epochs} epochs, device {args.device}")
        print(f"{'processes':<10} {'ms/step':>9} {'vs 1':>6} {'final loss':>11} {'wall s':>8}")
        for r in rows:
            print(f"{r['processes']:<10} {r['ms_per_step']:>9.1f} {r['ms_per_step'] / rows[0]['ms_per_step']:>6.2f} "
                  f"{r['final_loss']:>11.3f} {r['wall_s']:>8.1f}")


if __name__ == "__main__":
    main()
