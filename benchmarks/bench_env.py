"""Env throughput in one process: physics only, and rendering at 64/128 px, fast vs paper quality.

    python benchmarks/bench_env.py [--task relocate] [--steps 150] [--repeats 3]

Prints env steps/s (median of the repeats), wall time and peak memory per
setting, and the fast/paper ratio at each size, all measured in this run.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time

import numpy as np

import dexvil


def steps_per_second(env: dexvil.VisualHandEnv, steps: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, env.action_space.shape[0])).astype(np.float32)
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        _, _, _, truncated, _ = env.step(action)
        if truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="relocate", help="task to step (default: relocate)")
    parser.add_argument("--steps", type=int, default=150, help="env steps per repeat (default: 150)")
    parser.add_argument("--repeats", type=int, default=3, help="repeats per setting; the median is shown")
    args = parser.parse_args()

    settings = [("physics only", None, None)] + [
        (f"{size} px {quality}", size, quality) for size in (64, 128) for quality in ("fast", "paper")
    ]
    rates: dict[str, float] = {}
    print(f"task {args.task}, {args.steps} steps × {args.repeats} repeats, one process, camera vil_camera")
    print(f"{'setting':<16} {'steps/s':>9} {'wall s':>8} {'peak RSS MiB':>13}")
    for label, size, quality in settings:
        camera = "vil_camera" if size else None
        env = dexvil.make_env(args.task, camera=camera, size=size or 128, quality=quality or "fast")
        steps_per_second(env, 10, seed=0)  # warm-up: first frames compile shaders
        start = time.perf_counter()
        samples = [steps_per_second(env, args.steps, seed=i) for i in range(args.repeats)]
        wall = time.perf_counter() - start
        env.close()
        rates[label] = statistics.median(samples)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"{label:<16} {rates[label]:>9.1f} {wall:>8.1f} {peak:>13.0f}")
    for size in (64, 128):
        print(f"fast/paper at {size} px: {rates[f'{size} px fast'] / rates[f'{size} px paper']:.1f}×")


if __name__ == "__main__":
    main()
