"""Open a `dexvil dataset export --format lerobot` folder with LeRobot's own `LeRobotDataset` and compare it
with the HDF5 dataset it came from; exits 1 on any mismatch.

Run by scripts/check_lerobot.sh in a side venv holding lerobot 0.4.4 (and h5py, to read the HDF5 file by its
documented layout, independently of dexvil). Frames are decoded by torchcodec: LeRobot 0.4.4's "pyav"
backend calls `torchvision.io.VideoReader`, which torchvision 0.29 no longer has.

usage: python check_lerobot.py DATASET.hdf5 EXPORT_DIR
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import h5py
import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.video_utils import get_video_info

VIDEO_BACKEND = "torchcodec"
MAX_LEVELS = 4
"""Largest allowed |decoded − stored| pixel difference, in uint8 levels (yuv444p crf 0 measures ≤ 2)."""
MEAN_LEVELS = 1.0
STACK = (-0.02, -0.01, 0.0)
"""Timestamps (s) of a 3-frame stack at 100 fps, as dexvil's students see it (clamped at an episode's start)."""


def main(dataset: Path, root: Path) -> int:
    problems: list[str] = []

    def check(ok: bool, what: str) -> None:
        if not ok:
            problems.append(what)

    with h5py.File(dataset, "r") as file:
        env_args = json.loads(file["data"].attrs["env_args"])
        names = sorted((n for n in file["data"] if "num_samples" in file[f"data/{n}"].attrs),
                       key=lambda n: int(re.fullmatch(r"demo_(\d+)", n).group(1)))
        episodes = [{key: file[f"data/{name}/{path}"][()] for key, path in (
            ("state", "obs/proprio"), ("touch", "obs/touch"), ("action", "actions"), ("reward", "rewards"),
            ("done", "dones"), ("success", "success"),
            *((camera, f"obs/{camera}_image") for camera in env_args["cameras"]))} for name in names]
    cameras = env_args["cameras"]
    lengths = [len(episode["action"]) for episode in episodes]
    starts = np.cumsum([0, *lengths[:-1]])

    ds = LeRobotDataset(repo_id=f"dexvil/{env_args['task']}", root=root, video_backend=VIDEO_BACKEND)
    keys = [f"observation.images.{camera}" for camera in cameras]
    expected = {"observation.state", "observation.touch", "action", "next.reward", "next.done", "next.success",
                "timestamp", "frame_index", "episode_index", "index", "task_index", *keys}
    print(f"LeRobotDataset: {len(ds)} frames, {ds.num_episodes} episodes, fps {ds.fps}, "
          f"video backend {ds.video_backend}, cameras {', '.join(ds.meta.video_keys)}")
    check(len(ds) == sum(lengths), f"len {len(ds)} != {sum(lengths)} stored steps")
    check(ds.num_episodes == len(episodes), f"{ds.num_episodes} episodes != {len(episodes)}")
    check(ds.fps == 100, f"fps {ds.fps} != 100")
    check(set(ds.features) == expected, f"features {sorted(ds.features)} != {sorted(expected)}")
    for key in keys:
        probed = get_video_info(root / ds.meta.get_video_file_path(0, key))
        check(probed == ds.features[key]["info"], f"{key}: info.json {ds.features[key]['info']} != file {probed}")

    errors = {key: [] for key in keys}
    print(f"{'index':>6} {'ep':>3} {'t':>4} {'state':>6} {'action':>6} {'touch':>6} {'reward':>6} "
          + " ".join(f"{camera + ' mae/max':>18}" for camera in cameras))
    shown = {int(start + offset) for start, length in zip(starts, lengths) for offset in (0, 1, length // 2, length - 1)}
    for index in range(len(ds)):
        item = ds[index]
        ep = int(np.searchsorted(starts, index, side="right") - 1)
        t = index - int(starts[ep])
        stored = episodes[ep]
        same = {
            "state": torch.equal(item["observation.state"], torch.from_numpy(stored["state"][t])),
            "action": torch.equal(item["action"], torch.from_numpy(stored["action"][t])),
            "touch": torch.equal(item["observation.touch"], torch.from_numpy((stored["touch"][t] > 0).astype(np.float32))),
            "reward": item["next.reward"].item() == stored["reward"][t] and item["next.done"].item() == bool(
                stored["done"][t]) and item["next.success"].item() == bool(stored["success"][t]),
        }
        check(item["episode_index"].item() == ep and item["frame_index"].item() == t, f"index {index}: ep/t")
        check(item["task"] == ds.meta.tasks.index[0], f"index {index}: task {item['task']!r}")
        for what, ok in same.items():
            check(ok, f"index {index} (episode {ep}, step {t}): {what} differs")
        cells = []
        for camera in cameras:
            key = f"observation.images.{camera}"
            decoded = (item[key].permute(1, 2, 0).numpy() * 255).round().astype(np.int16)
            error = np.abs(decoded - stored[camera][t].astype(np.int16))
            errors[key].append(error)
            cells.append(f"{error.mean():9.3f}/{error.max():<8d}")
        if index in shown:
            print(f"{index:6d} {ep:3d} {t:4d} " + " ".join(f"{'ok' if same[k] else 'DIFF':>6}" for k in same)
                  + " " + " ".join(cells))
    for key, values in errors.items():
        error = np.stack(values)
        print(f"{key}: decoded vs stored over {len(error)} frames: mean {error.mean():.3f}, max {error.max()} "
              f"(of 255); {np.mean(error == 0) * 100:.1f}% of values exact")
        check(error.mean() <= MEAN_LEVELS and error.max() <= MAX_LEVELS,
              f"{key}: decode error mean {error.mean():.3f} / max {error.max()} over tolerance")

    # A frame stack through delta_timestamps: LeRobot maps timestamps to frames of the right episode.
    key = f"observation.images.{cameras[0]}"
    stacked = LeRobotDataset(repo_id=f"dexvil/{env_args['task']}", root=root, video_backend=VIDEO_BACKEND,
                             delta_timestamps={key: list(STACK)})
    for index in (int(starts[-1]), int(starts[-1]) + 1, int(starts[-1]) + 50):
        item = stacked[index]
        t = index - int(starts[-1])
        want = np.stack([episodes[-1][cameras[0]][max(t + round(dt * ds.fps), 0)] for dt in STACK]).astype(np.int16)
        got = (item[key].permute(0, 2, 3, 1).numpy() * 255).round().astype(np.int16)
        check(np.abs(got - want).max() <= MAX_LEVELS, f"stack at index {index}: frames of the wrong steps")
        check(item[f"{key}_is_pad"].tolist() == [t + round(dt * ds.fps) < 0 for dt in STACK], f"pad at {index}")
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=16, shuffle=True)))
    print(f"delta_timestamps {list(STACK)} stack: {tuple(item[key].shape)}; "
          f"DataLoader batch: {tuple(batch[key].shape)} {batch[key].dtype}")
    for problem in problems:
        print(f"MISMATCH: {problem}")
    print("all checks passed" if not problems else f"{len(problems)} mismatches")
    return 1 if problems else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2])))
