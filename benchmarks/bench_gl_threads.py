"""llvmpipe's threads per frame: env steps/s and 2-worker collection with LP_NUM_THREADS 0, 1 and Mesa's default.

    python benchmarks/bench_gl_threads.py [--task relocate] [--steps 150] [--episodes 4] [--repeats 3]

Mesa's software renderer splits each frame over one thread per CPU unless
LP_NUM_THREADS says otherwise; dexvil sets 0 (draw on the calling thread) when
it is unset. Each setting runs in its own process (Mesa reads the variable once),
the settings alternate, and each cell is the median of `--repeats`; ratios are
against Mesa's default, measured in the same run. Software EGL only: a GPU
driver ignores the variable.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def child(task: str, steps: int, episodes: int) -> dict[str, float]:
    """Steps/s of one env at 64 and 128 px (fast quality), and of a 2-worker collection at 64 px."""
    import numpy as np

    import dexvil
    from dexvil.jobs.collect import CollectConfig, collect

    rates = {}
    for size in (64, 128):
        env = dexvil.make_env(task, size=size)
        actions = np.random.default_rng(0).uniform(-1, 1, (steps, env.action_space.shape[0])).astype(np.float32)
        env.reset(seed=0)
        env.step(actions[0])  # the first frame compiles shaders
        start = time.perf_counter()
        for action in actions:
            if env.step(action)[3]:
                env.reset()
        rates[f"env {size} px"] = steps / (time.perf_counter() - start)
        env.close()
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        report = collect(CollectConfig(task=task, episodes=episodes, out=Path(folder) / "demos.hdf5", size=64,
                                       workers=2), progress=False)
        rates["collect 64 px, 2 workers"] = report.frames_now / (time.perf_counter() - start)
    return rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="relocate", help="task to step (default: relocate)")
    parser.add_argument("--steps", type=int, default=150, help="env steps per measurement (default: 150)")
    parser.add_argument("--episodes", type=int, default=4, help="expert episodes collected (default: 4)")
    parser.add_argument("--repeats", type=int, default=3, help="repeats per setting; the median is shown")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.task, args.steps, args.episodes)))
        return

    cpus = len(os.sched_getaffinity(0))
    # Mesa's default is one thread per CPU; it is named, since unset gets dexvil's 0.
    settings = {"0 (dexvil's default)": "0", "1": "1", f"{cpus} (Mesa's default here)": str(cpus)}
    samples: dict[str, list[dict[str, float]]] = {label: [] for label in settings}
    for _ in range(args.repeats):
        for label, value in settings.items():
            env = {**os.environ, "LP_NUM_THREADS": value}
            output = subprocess.run(
                [sys.executable, __file__, "--child", "--task", args.task, "--steps", str(args.steps),
                 "--episodes", str(args.episodes)],
                env=env, capture_output=True, text=True, check=True,
            ).stdout
            samples[label].append(json.loads(output.strip().splitlines()[-1]))
    columns = list(samples[next(iter(settings))][0])
    medians = {label: [statistics.median(s[c] for s in runs) for c in columns] for label, runs in samples.items()}
    baseline = medians[list(settings)[-1]]
    print(f"task {args.task}, MUJOCO_GL={os.environ.get('MUJOCO_GL', 'egl')}, {cpus} CPUs, "
          f"steps/s (median of {args.repeats}; × Mesa's default)")
    print(f"{'LP_NUM_THREADS':<26}" + "".join(f"{c:>30}" for c in columns))
    for label, values in medians.items():
        cells = "".join(f"{f'{v:.1f} ({v / b:.2f}×)':>30}" for v, b in zip(values, baseline))
        print(f"{label:<26}{cells}")


if __name__ == "__main__":
    main()
