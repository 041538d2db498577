"""Env throughput in one process: physics only, and rendering at 64/128 px, fast vs paper quality.

    python benchmarks/bench_env.py [--task relocate] [--steps 150] [--repeats 3]

Prints env steps/s (median of the repeats), wall time and peak memory per
setting, and the fast/paper ratio at each size, all measured in this run.
Then the time to set up a renderer and to draw one frame, dexvil's
`FrameRenderer` (one OpenGL context per thread) against `mujoco.Renderer`
(a context per renderer), alternating, medians of `--repeats` × 3.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time

import mujoco
import numpy as np

import dexvil
from dexvil.sim.renderer import create_renderer, without_shadows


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
    compare_renderers(args.task, size=64, repeats=3 * args.repeats)


def fast_mujoco_renderer(model: mujoco.MjModel, size: int) -> mujoco.Renderer:
    """`mujoco.Renderer` with dexvil's fast quality (the model's multisampling is already off)."""
    renderer = mujoco.Renderer(model, size, size)
    without_shadows(renderer.scene)
    return renderer


def compare_renderers(task: str, size: int, repeats: int) -> None:
    """Set-up and frame times of dexvil's renderer and of mujoco.Renderer, on one env's model."""
    env = dexvil.make_env(task, camera=None)
    env.reset(seed=0)
    kinds = {
        "dexvil FrameRenderer": lambda: create_renderer(env.model, size),
        "mujoco.Renderer": lambda: fast_mujoco_renderer(env.model, size),
    }
    setup: dict[str, list[float]] = {kind: [] for kind in kinds}
    first_frame: dict[str, list[float]] = {kind: [] for kind in kinds}
    frame: dict[str, list[float]] = {kind: [] for kind in kinds}
    for _ in range(repeats + 1):  # the first round warms up (the process's first context compiles shaders)
        for kind, make in kinds.items():
            start = time.perf_counter()
            renderer = make()
            setup[kind].append(time.perf_counter() - start)
            renderer.update_scene(env.data, camera="vil_camera")
            first = time.perf_counter()
            renderer.render()
            first_frame[kind].append(time.perf_counter() - first)
            start = time.perf_counter()
            for _ in range(20):
                renderer.update_scene(env.data, camera="vil_camera")
                renderer.render()
            frame[kind].append((time.perf_counter() - start) / 20)
            renderer.close()
    print(f"\nrenderer on {task} at {size} px, fast quality, median of {repeats}")
    print(f"{'renderer':<22} {'set-up ms':>10} {'1st frame ms':>13} {'next frames ms':>15}")
    medians = {kind: [statistics.median(times[kind][1:]) for times in (setup, first_frame, frame)] for kind in kinds}
    for kind, times in medians.items():
        print(f"{kind:<22} {1000 * times[0]:>10.0f} {1000 * times[1]:>13.1f} {1000 * times[2]:>15.2f}")
    ratios = [old / new for new, old in zip(*medians.values())]
    print(f"mujoco.Renderer / FrameRenderer: set-up {ratios[0]:.1f}×, 1st frame {ratios[1]:.1f}×, "
          f"next frames {ratios[2]:.2f}×")
    env.close()


if __name__ == "__main__":
    main()
