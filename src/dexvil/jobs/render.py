"""Re-render a dataset's stored sim states from other cameras or at another size.

One set of rollouts serves every viewpoint (Table I's six pen views): states,
labels, proprioception and touch are copied; only the images are new.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dexvil.core.errors import ConfigError
from dexvil.core.tasks import get_task
from dexvil.data.hdf5 import (
    DemoWriter,
    completed_demos,
    demo_index,
    demo_name,
    open_hdf5,
    read_env_args,
    read_episode,
)
from dexvil.execution.workers import report_above, run_jobs
from dexvil.sim.env import VisualHandEnv, check_camera, env_from_config
from dexvil.sim.rollout import EnvConfig


@dataclass(frozen=True)
class RenderJob:
    """What a render worker needs: the input file and the cameras to draw."""

    dataset: Path
    cameras: tuple[str, ...]


def render_states(env: VisualHandEnv, states: np.ndarray, cameras: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Frames of every camera for each sim state, (T, H, W, 3) uint8 per camera."""
    frames = {camera: np.empty((len(states), env.size, env.size, 3), np.uint8) for camera in cameras}
    for t, state in enumerate(states):
        env.set_sim_state(state)
        for camera in cameras:
            frames[camera][t] = env.render_frame(camera)
    return frames


def _render_demo(env: VisualHandEnv, job: RenderJob, index: int) -> dict[str, np.ndarray]:
    with open_hdf5(job.dataset) as file:
        states = file[f"data/{demo_name(index)}/states"][()]
    return render_states(env, states, job.cameras)


def rerender(
    dataset: Path,
    out: Path,
    cameras: tuple[str, ...],
    size: int,
    *,
    quality: str = "fast",
    workers: int = 1,
    compression: str = "gzip",
    progress: bool = True,
) -> int:
    """Write `out`: `dataset` with images of `cameras` at `size`; returns the demos written now."""
    dataset, out = Path(dataset), Path(out)
    if dataset.resolve() == out.resolve():
        raise ConfigError("Re-render into a new file: --out must differ from --dataset.")
    with open_hdf5(dataset) as source:
        env_args = read_env_args(source)
        demos = completed_demos(source)
    spec = get_task(env_args["task"])
    for camera in cameras:
        check_camera(spec, camera)
    new_args = {**env_args, "cameras": list(cameras), "size": size, "quality": quality}
    config = EnvConfig(task=spec.name, camera=cameras[0], size=size, frames=1, touch="off", quality=quality)
    written, start = 0, time.perf_counter()
    with DemoWriter(out, new_args, compression=compression) as writer, open_hdf5(dataset) as source:
        writer.ensure_attr("rendered_from", {"dataset": str(dataset.resolve()), "env_args": env_args})
        todo = [demo_index(name) for name in demos if demo_index(name) not in writer.done_indices()]
        with tqdm(total=len(demos), initial=len(demos) - len(todo), desc="render", unit="ep",
                  disable=not progress, dynamic_ncols=True) as bar:
            try:
                for index, images in run_jobs(
                    _render_demo, partial(env_from_config, config), RenderJob(dataset, tuple(cameras)), todo, workers=workers,
                    key_name="episode", on_failure=report_above(bar),
                ):
                    episode = read_episode(source, demo_name(index), cameras=())
                    episode.images = images
                    writer.write(index, episode)
                    written += 1
                    frames = written * episode.num_samples * len(cameras)
                    bar.update(1)
                    bar.set_postfix(frames_per_s=f"{frames / (time.perf_counter() - start):.0f}")
            except KeyboardInterrupt:
                writer.close()  # counts an episode whose write the interrupt cut short after it was on disk
                raise KeyboardInterrupt(
                    f"interrupted: {len(writer.done_indices())} of {len(demos)} episodes are rendered in {out}; "
                    "rerun the same command to resume."
                ) from None
    return written
