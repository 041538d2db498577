"""What a dataset file holds, and which of its episodes are broken."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import h5py

from dexvil.data.hdf5 import (
    completed_demos,
    image_key,
    open_hdf5,
    read_env_args,
    rejected_episodes,
    split_demos,
    unfinished_demos,
)

_PER_STEP = ("actions", "executed_actions", "states", "rewards", "dones", "success", "obs/proprio", "obs/touch", "obs/state")


@dataclass(frozen=True)
class DatasetInfo:
    path: str
    task: str
    cameras: list[str]
    size: int
    quality: str
    episodes: int
    train_episodes: int
    valid_episodes: int
    rejected_episodes: int
    frames: int
    """Frames per camera (= samples)."""
    source_success_rate: float | None
    bytes_per_frame: dict[str, float]
    """Stored (compressed) bytes per frame, by camera."""
    raw_bytes_per_frame: int
    file_bytes: int
    broken: dict[str, str]
    """Episode name → what is wrong with it."""

    def describe(self) -> str:
        """The info as lines of text (`dexvil dataset info`)."""
        rate = "n/a" if self.source_success_rate is None else f"{self.source_success_rate:.2f}"
        lines = [f"{self.path} ({self.file_bytes / 2**20:.1f} MiB)",
                 f"  task {self.task}, cameras {', '.join(self.cameras)}, {self.size}×{self.size} px, "
                 f"quality {self.quality}",
                 f"  episodes {self.episodes} (train {self.train_episodes}, valid {self.valid_episodes}), rejected "
                 f"{self.rejected_episodes}, frames {self.frames} per camera, source success {rate}"]
        lines += [f"  {camera}: {stored:.0f} bytes per frame on disk ({self.raw_bytes_per_frame} raw, "
                  f"{self.raw_bytes_per_frame / stored if stored else 0:.1f}× smaller)"
                  for camera, stored in self.bytes_per_frame.items()]
        lines += [f"  broken: {name}: {problem}" for name, problem in self.broken.items()]
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return asdict(self)


def inspect_dataset(path: Path) -> DatasetInfo:
    """Summarise `path`; episodes that are unfinished or unreadable are named in `broken`."""
    path = Path(path)
    with open_hdf5(path) as file:
        env_args = read_env_args(file)
        cameras = env_args["cameras"]
        demos = completed_demos(file)
        broken = {name: "unfinished (interrupted while being written)" for name in unfinished_demos(file)}
        frames, successes, stored = 0, 0, dict.fromkeys(cameras, 0)
        for name in demos:
            problem = _check_episode(file[f"data/{name}"], cameras)
            if problem:
                broken[name] = problem
                continue
            group = file[f"data/{name}"]
            frames += int(group.attrs["num_samples"])
            successes += bool(group.attrs["episode_success"])
            for camera in cameras:
                stored[camera] += group[image_key(camera)].id.get_storage_size()
        good = len(demos) - sum(name in broken for name in demos)
        return DatasetInfo(
            path=str(path),
            task=env_args["task"],
            cameras=cameras,
            size=env_args["size"],
            quality=env_args["quality"],
            episodes=good,
            train_episodes=len([n for n in split_demos(file, "train") if n not in broken]),
            valid_episodes=len([n for n in split_demos(file, "valid") if n not in broken]),
            rejected_episodes=len(rejected_episodes(file)),
            frames=frames,
            source_success_rate=successes / good if good else None,
            bytes_per_frame={camera: stored[camera] / frames if frames else 0.0 for camera in cameras},
            raw_bytes_per_frame=env_args["size"] ** 2 * 3,
            file_bytes=path.stat().st_size,
            broken=broken,
        )


def _check_episode(group: h5py.Group, cameras: list[str]) -> str | None:
    """Why an episode is unusable, or None."""
    length = int(group.attrs["num_samples"])
    for key in (*_PER_STEP, *(image_key(camera) for camera in cameras)):
        if key not in group:
            return f"missing {key}"
        dataset = group[key]
        if dataset.shape[0] != length:
            return f"{key} has {dataset.shape[0]} rows, expected {length}"
        try:
            dataset[-1]  # reads the last chunk: fails where the file was cut short
        except (OSError, ValueError) as error:
            return f"{key} is unreadable ({error})"
    return None
