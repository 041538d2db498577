"""Collection throughput: dexvil's parallel fast collection vs the naive way, and frame compression.

    python benchmarks/bench_collect.py [--task relocate] [--episodes 10] [--naive-episodes 2] [--full]

Collects relocate expert demonstrations at 128×128 into HDF5 with 1 and 2
workers (fast rendering), and the naive way (MuJoCo's default rendering, one
process) in the same run; then writes one episode's frames with each
compression. `--full` also times the target job: 100 episodes with 2 workers. `--randomize-repeats N`
times domain randomisation's cost: 2 workers with and without `--randomize all --randomize-level hard`
(every shift factor drawn at every reset), alternating N times in the same run, medians.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

import h5py

from dexvil.data.inspect import inspect_dataset
from dexvil.jobs.collect import CollectConfig, collect


def run(task: str, episodes: int, workers: int, quality: str, folder: Path, compression: str = "gzip",
        randomize: str = "") -> dict:
    out = folder / f"{task}_{quality}_{workers}w_{episodes}{'_' + randomize if randomize else ''}.hdf5"
    out.unlink(missing_ok=True)  # a repeat collects anew
    start = time.perf_counter()
    report = collect(CollectConfig(task=task, episodes=episodes, out=out, size=128, quality=quality,
                                   workers=workers, compression=compression, randomize=randomize,
                                   randomize_level="hard"), progress=False)
    wall = time.perf_counter() - start
    info = inspect_dataset(out)
    return {"steps_per_s": report.frames_now / wall, "wall_s": wall, "frames": report.frames_now,
            "bytes_per_frame": info.bytes_per_frame["vil_camera"], "path": out}


def compression_table(dataset: Path, folder: Path) -> None:
    with h5py.File(dataset) as file:
        frames = file["data/demo_0/obs/vil_camera_image"][()]
    print(f"\nframe compression ({len(frames)} frames of 128×128×3, chunked per frame, median of 3 writes)")
    print(f"{'filter':<8} {'write ms/frame':>15} {'read ms/frame':>14} {'bytes/frame':>12} {'speed×size':>11}")
    for name, options in (("gzip-1", {"compression": "gzip", "compression_opts": 1}),
                          ("gzip-4", {"compression": "gzip", "compression_opts": 4}),
                          ("lzf", {"compression": "lzf"}), ("none", {})):
        path = folder / f"compression_{name}.hdf5"
        writes = []
        for _ in range(3):
            with h5py.File(path, "w") as file:
                start = time.perf_counter()
                dataset_ = file.create_dataset("frames", data=frames, chunks=(1, *frames.shape[1:]), **options)
                file.flush()
                writes.append((time.perf_counter() - start) / len(frames) * 1e3)
                stored = dataset_.id.get_storage_size() / len(frames)
        with h5py.File(path) as file:
            start = time.perf_counter()
            file["frames"][()]
            read = (time.perf_counter() - start) / len(frames) * 1e3
        write = statistics.median(writes)
        print(f"{name:<8} {write:>15.3f} {read:>14.3f} {stored:>12.0f} {write * stored / 1e3:>11.1f}")


def randomization_table(task: str, episodes: int, repeats: int, folder: Path) -> None:
    """Collection speed with every shift factor randomised at hard against none, alternating, 2 workers."""
    settings = {"none": "", "all factors at hard": "all"}
    rates: dict[str, list[float]] = {label: [] for label in settings}
    for _ in range(repeats):
        for label, randomize in settings.items():
            rates[label].append(run(task, episodes, 2, "fast", folder, randomize=randomize)["steps_per_s"])
    medians = {label: statistics.median(values) for label, values in rates.items()}
    print(f"\ndomain randomisation ({episodes} episodes, 2 workers, {repeats} alternating runs, median steps/s)")
    print(f"{'randomize':<22} {'steps/s':>8} {'runs':>24} {'vs none':>8}")
    for label, value in medians.items():
        runs = ", ".join(f"{rate:.0f}" for rate in rates[label])
        print(f"{label:<22} {value:>8.1f} {runs:>24} {value / medians['none']:>7.2f}×")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="relocate")
    parser.add_argument("--episodes", type=int, default=10, help="episodes per fast configuration (default: 10)")
    parser.add_argument("--naive-episodes", type=int, default=2, help="episodes for the naive baseline (default: 2)")
    parser.add_argument("--full", action="store_true", help="also collect 100 episodes with 2 workers")
    parser.add_argument("--randomize-repeats", type=int, default=0,
                        help="also time domain randomisation (all factors, hard) against none, N alternating runs")
    args = parser.parse_args()
    print(f"{args.task}, 128×128 vil_camera, gzip-1 frames, {os.cpu_count()} CPUs, MUJOCO_GL={os.environ['MUJOCO_GL']}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        rows = {
            "naive (paper quality, 1 process)": run(args.task, args.naive_episodes, 1, "paper", folder),
            "dexvil fast, 1 worker": run(args.task, args.episodes, 1, "fast", folder),
            "dexvil fast, 2 workers": run(args.task, args.episodes, 2, "fast", folder),
        }
        if args.full:
            rows["dexvil fast, 2 workers, 100 episodes"] = run(args.task, 100, 2, "fast", folder)
        naive = rows["naive (paper quality, 1 process)"]["steps_per_s"]
        one = rows["dexvil fast, 1 worker"]["steps_per_s"]
        print(f"\n{'configuration':<38} {'frames':>7} {'wall s':>8} {'steps/s':>8} {'vs naive':>9} {'vs 1 worker':>12} {'B/frame':>8}")
        for label, row in rows.items():
            print(f"{label:<38} {row['frames']:>7} {row['wall_s']:>8.1f} {row['steps_per_s']:>8.1f} "
                  f"{row['steps_per_s'] / naive:>8.1f}× {row['steps_per_s'] / one:>11.2f}× {row['bytes_per_frame']:>8.0f}")
        print(f"peak RSS of this process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB "
              "(workers not included)")
        compression_table(rows["dexvil fast, 1 worker"]["path"], folder)
        if args.randomize_repeats:
            randomization_table(args.task, args.episodes, args.randomize_repeats, folder)


if __name__ == "__main__":
    main()
