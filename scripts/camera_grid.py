"""The tasks through the student's camera, and every camera of every task: two PNGs for the docs.

    python scripts/camera_grid.py [--size 128] [--seed 0] [--out docs/images]

`tasks.png`: each task's first frame from `vil_camera` (the paper's view), side by side. `cameras.png`: one row
per task, one column per camera it renders from (`dexvil tasks` lists them), the same first frame of the same
episode seed (a training seed: no evaluation episode is drawn).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from dexvil.core.tasks import TASKS
from dexvil.sim.env import make_env


def first_frame(task: str, camera: str, size: int, seed: int):
    env = make_env(task, camera=camera, size=size, frames=1)
    obs, _ = env.reset(seed=seed)
    env.close()
    return obs["rgb"][-1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("docs/images"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    frames = {task: {camera: first_frame(task, camera, args.size, args.seed) for camera in spec.cameras}
              for task, spec in TASKS.items()}

    figure, axes = plt.subplots(1, len(frames), figsize=(2.2 * len(frames), 2.45), dpi=110)
    for axis, (task, views) in zip(axes, frames.items(), strict=True):
        axis.imshow(views["vil_camera"], interpolation="nearest")
        axis.set_title(task, fontsize=10)
        axis.set_xticks([]), axis.set_yticks([])
    figure.tight_layout()
    figure.savefig(args.out / "tasks.png")

    columns = max(len(views) for views in frames.values())
    figure, axes = plt.subplots(len(frames), columns, figsize=(1.6 * columns, 1.8 * len(frames)), dpi=110,
                                squeeze=False)
    for row, (task, views) in enumerate(frames.items()):
        for column in range(columns):
            axis = axes[row, column]
            axis.set_xticks([]), axis.set_yticks([])
            if column >= len(views):
                axis.axis("off")
                continue
            camera, frame = list(views.items())[column]
            axis.imshow(frame, interpolation="nearest")
            axis.set_title(camera, fontsize=6)
            if column == 0:
                axis.set_ylabel(task, fontsize=9)
    figure.tight_layout()
    figure.savefig(args.out / "cameras.png")
    print(args.out / "tasks.png", args.out / "cameras.png")


if __name__ == "__main__":
    main()
