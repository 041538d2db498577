"""GPU check, one table: EGL rendering on the GPU, training speed on CUDA, and a door BC run at 128².

    benchmarks/gpu_check.sh            # on a GPU machine (≤ 8 minutes); see that script for the set-up

Rows: (1) expert collection at 128² with 1, 4 and 8 workers, each with its own
EGL context on the NVIDIA driver (rendered steps/s); (2) train samples/s of the
paper's network at 64² and 128², batch 128, bf16 autocast, device-resident
dataset, with and without `torch.compile`, baseline vs encode-once (same code as
`bench_train.py`); (3) `dexvil train` BC on 100 door demonstrations at 128² on
CUDA (auto precision: bf16) until its held-out success reaches ≥ 0.95 on 50
episodes, with its wall time. Every CUDA-only branch of dexvil runs here:
`--device auto` resolving to CUDA, the device-resident `DemoDataset`, bf16
autocast, `torch.compile` on CUDA, and evaluation of a CUDA-trained run on CPU
workers. (NCCL DDP needs two GPUs: `--ddp 2` is not run on a one-GPU machine.)
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import torch
from bench_train import dataset, train_row

from dexvil.cli.commands import main as dexvil
from dexvil.jobs.collect import CollectConfig, collect


def rendering(folder: Path, workers: list[int], episodes: int) -> list[dict]:
    rows = []
    for count in workers:
        start = time.perf_counter()
        report = collect(CollectConfig(task="door", episodes=episodes, out=folder / f"render_{count}.hdf5", size=128,
                                       workers=count), progress=False)
        rows.append({"check": f"EGL collection, 128², {count} workers", "value": report.frames_now /
                     (time.perf_counter() - start), "unit": "steps/s"})
    return rows


def training(folder: Path, steps: int) -> list[dict]:
    rows = []
    for size in (64, 128):
        data = dataset(folder, size, device="cuda", workers=8)
        for compile in (False, True):
            for path in ("baseline", "windows"):
                row = train_row(data, "flatten", path, 128, os.cpu_count() or 1, steps, compile=compile, bf16=True)
                rows.append({"check": f"train {size}², batch 128, bf16, {path}, compile {'on' if compile else 'off'}",
                             "value": row["samples_per_s"], "unit": "samples/s"})
    return rows


def door_bc(folder: Path, minutes: float) -> list[dict]:
    data = folder / "door_128px_100.hdf5"
    start = time.perf_counter()
    collect(CollectConfig(task="door", episodes=100, out=data, size=128, workers=8), progress=False)
    collected = time.perf_counter() - start
    run = folder / "door_bc_128"
    status = dexvil(["train", "--dataset", str(data), "--out", str(run), "--epochs", "30", "--eval-every", "1",
                     "--eval-episodes", "50", "--workers", "8", "--device", "auto", "--max-minutes", str(minutes)])
    lines = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()] if status == 0 else []
    reached = next((m for m in lines if m.get("success_rate", 0) >= 0.95), None)
    wall = time.perf_counter() - start
    rows = [{"check": "door: 100 demonstrations at 128², 8 workers", "value": collected, "unit": "s"}]
    for m in lines:
        rows.append({"check": f"door BC 128² epoch {m['epoch']}: success on 50 held-out", "value": m["success_rate"],
                     "unit": f"after {m['train_seconds']:.0f} s of training"})
    rows.append({"check": "door BC 128²: first epoch with success ≥ 0.95", "value": reached["epoch"] if reached else -1,
                 "unit": f"wall {wall:.0f} s in all (collection + training + evaluation)"})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("gpu_check"), help="working folder")
    parser.add_argument("--json", type=Path, help="also write the rows as JSON")
    parser.add_argument("--bc-minutes", type=float, default=2.5, help="training-time cap of the door BC run")
    args = parser.parse_args()
    if not torch.cuda.is_available():
        raise SystemExit("gpu_check: PyTorch sees no CUDA GPU here; run it on a GPU machine.")
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"device: {torch.cuda.get_device_name()}, torch {torch.__version__}", flush=True)
    rows = []
    for part in (lambda: rendering(args.out, [1, 4, 8], 8), lambda: training(args.out, 8),
                 lambda: door_bc(args.out, args.bc_minutes)):
        rows += part()
        for row in rows[-3:]:
            print(json.dumps(row), flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    print("\n| check | value | unit |\n|---|---:|---|")
    for row in rows:
        print(f"| {row['check']} | {row['value']:.2f} | {row['unit']} |")


if __name__ == "__main__":
    main()
