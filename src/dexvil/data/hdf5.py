"""The HDF5 dataset layout (robomimic-compatible), written safely and read with clear errors.

```
/data                      attrs: env_args (JSON), format_version, total (samples), rejected (JSON episode list)
/data/demo_<i>/actions, executed_actions, states, rewards, dones, success
/data/demo_<i>/obs/<camera>_image, obs/proprio, obs/touch, obs/state
/data/demo_<i>             attrs: seed, source, action_noise, beta, episode_success, goal_achieved_steps,
                           num_samples (written last: an episode without it is unfinished)
/mask/train, /mask/valid   demo names (episode i is validation when i % 10 == 9)
/stats/<key>_mean, _std    normalisation statistics over the train demos
```

env_args holds dexvil's keys (task, cameras, size, quality, horizon, touch) and,
from format version 2, the keys robomimic reads (`env_name`: the gymnasium id,
`type`: robomimic's gym env type, `env_kwargs`: `gymnasium.make`'s arguments for
the env that recorded the frames); `read_env_args` returns dexvil's keys of
either version.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from dexvil.core.choices import Compression
from dexvil.core.choices import check as check_choice
from dexvil.core.errors import DatasetError, MissingFileError
from dexvil.core.tasks import gym_id
from dexvil.data.episode import Episode

FORMAT_VERSION = 2
"""1: dexvil's env_args only; 2: robomimic's env_args keys and /data attrs total added."""
ROBOMIMIC_GYM_TYPE = 2
"""robomimic's `EnvType.GYM_TYPE` (robomimic/envs/env_base.py): a gymnasium-style env made by id."""
ROBOMIMIC_KEYS = ("env_name", "type", "env_kwargs")
VALID_EVERY = 10
# Frames: gzip at level 1 (benchmarks/bench_collect.py): within a few % of lzf in speed × size,
# smaller files, and readable by every HDF5 tool (lzf needs h5py's filter).
_FILTERS = {"gzip": {"compression": "gzip", "compression_opts": 1}, "lzf": {"compression": "lzf"}, "none": {}}
STATS_KEYS = {"proprio": "obs/proprio", "action": "actions"}
_DEMO = re.compile(r"demo_(\d+)$")
_SPACE_MARGIN = 256 * 2**10  # bytes kept free beyond an episode's raw size, for HDF5's metadata


def demo_name(index: int) -> str:
    return f"demo_{index}"


def demo_index(name: str) -> int:
    match = _DEMO.match(name)
    if match is None:
        raise DatasetError(f"{name!r} is not a demo name (demo_<i>).")
    return int(match.group(1))


def image_key(camera: str) -> str:
    return f"obs/{camera}_image"


def is_valid_episode(index: int) -> bool:
    return index % VALID_EVERY == VALID_EVERY - 1


def open_hdf5(path: Path, mode: str = "r") -> h5py.File:
    """Open a dataset file; a truncated or corrupt one is a `DatasetError`, not an h5py traceback."""
    path = Path(path)
    if mode == "r" and not path.is_file():
        raise MissingFileError(f"No dataset at {path}.")
    try:
        return h5py.File(path, mode)
    except OSError as error:
        if "unable to lock file" in str(error).lower():
            raise DatasetError(f"{path} is open for writing elsewhere (another collect or render?): {error}.") from None
        raise DatasetError(
            f"{path} is not a readable HDF5 dataset ({error}): it is truncated or corrupt; "
            "restore a copy, or delete it and collect again."
        ) from None


def read_env_args(file: h5py.File) -> dict[str, Any]:
    """dexvil's env_args of a dataset of any format version (robomimic's keys left out)."""
    if "data" not in file or "env_args" not in file["data"].attrs:
        raise DatasetError(f"{file.filename} is not a dexvil dataset: it has no /data env_args.")
    stored = json.loads(file["data"].attrs["env_args"])
    return {key: value for key, value in stored.items() if key not in ROBOMIMIC_KEYS}


def robomimic_env_args(env_args: dict[str, Any]) -> dict[str, Any]:
    """env_args as written: dexvil's keys plus robomimic's, for the env that recorded the first camera."""
    env_kwargs = {"camera": env_args["cameras"][0], "size": env_args["size"], "frames": 1,
                  "touch": env_args["touch"], "quality": env_args["quality"]}
    return {**env_args, "env_name": gym_id(env_args["task"]), "type": ROBOMIMIC_GYM_TYPE, "env_kwargs": env_kwargs}


def completed_demos(file: h5py.File) -> list[str]:
    """Names of the finished episodes, by episode index."""
    if "data" not in file:
        return []
    names = [name for name, group in file["data"].items() if _DEMO.match(name) and "num_samples" in group.attrs]
    return sorted(names, key=demo_index)


def unfinished_demos(file: h5py.File) -> list[str]:
    """Episodes whose writing was interrupted (no num_samples attr)."""
    if "data" not in file:
        return []
    return [name for name, group in file["data"].items() if _DEMO.match(name) and "num_samples" not in group.attrs]


def rejected_episodes(file: h5py.File) -> list[int]:
    return json.loads(file["data"].attrs.get("rejected", "[]")) if "data" in file else []


def split_demos(file: h5py.File, split: str) -> list[str]:
    """Demo names of a split ("train", "valid" or "all"), from /mask (or the index rule)."""
    demos = completed_demos(file)
    if split == "all":
        return demos
    if split not in ("train", "valid"):
        raise ValueError(f"Unknown split {split!r}: choose train, valid or all.")
    if f"mask/{split}" in file:
        listed = {name.decode() if isinstance(name, bytes) else name for name in file[f"mask/{split}"][()]}
        return [name for name in demos if name in listed]
    return [name for name in demos if is_valid_episode(demo_index(name)) == (split == "valid")]


def episode_lengths(file: h5py.File, split: str) -> list[int]:
    """Steps of each finished episode of a split, in `split_demos` order."""
    return [int(file[f"data/{name}"].attrs["num_samples"]) for name in split_demos(file, split)]


def compute_stats(file: h5py.File, demos: Iterable[str]) -> dict[str, np.ndarray]:
    """Mean and std of proprioception and actions over `demos` (float32)."""
    demos = list(demos)
    if not demos:
        raise DatasetError(f"{file.filename} has no episodes to compute statistics from.")
    stats: dict[str, np.ndarray] = {}
    for key, path in STATS_KEYS.items():
        values = np.concatenate([file[f"data/{name}/{path}"][()] for name in demos]).astype(np.float64)
        stats[f"{key}_mean"] = values.mean(axis=0).astype(np.float32)
        stats[f"{key}_std"] = values.std(axis=0).astype(np.float32)
    return stats


def stored_stats(file: h5py.File, demos: list[str]) -> dict[str, np.ndarray] | None:
    """The stored statistics if they were computed over exactly `demos`."""
    if "stats" not in file or json.loads(file["stats"].attrs.get("demos", "null")) != demos:
        return None
    return {name: file["stats"][name][()] for name in file["stats"]}


def write_stats(file: h5py.File, stats: dict[str, np.ndarray], demos: list[str]) -> None:
    if "stats" in file:
        del file["stats"]
    group = file.create_group("stats")
    for name, value in stats.items():
        group.create_dataset(name, data=value)
    group.attrs["demos"] = json.dumps(demos)


class DemoWriter:
    """Appends finished episodes to a dataset file, each durable before the next.

    Opening an existing file checks that its env_args match (no silent mixing
    of tasks, cameras or sizes) and drops any unfinished episode, so a rerun
    resumes where an interrupted one stopped.
    """

    def __init__(self, path: Path, env_args: dict[str, Any], compression: str = "gzip") -> None:
        check_choice(Compression, compression, "compression")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.env_args = dict(env_args)
        self._filters = _FILTERS[compression]
        self._file = open_hdf5(self.path, "a")
        try:
            self._prepare()
        except BaseException:
            self._file.close()
            raise

    def _prepare(self) -> None:
        data = self._file.require_group("data")
        if "env_args" in data.attrs:
            self._check_same(read_env_args(self._file), self.env_args)
        # A version 1 file being resumed is brought to version 2 (its metadata only).
        data.attrs["env_args"] = json.dumps(robomimic_env_args(self.env_args))
        data.attrs["format_version"] = FORMAT_VERSION
        self._read_finished()
        self._rejected = set(rejected_episodes(self._file))
        self._sync()

    def _read_finished(self) -> None:
        """Take the finished episodes from the file itself, dropping any an interrupt left half-written (it is
        recorded again); kept in memory from here on, so writing episode n does not rescan the n before it."""
        data = self._file["data"]
        for name in unfinished_demos(self._file):
            del data[name]
        self._finished = completed_demos(self._file)
        data.attrs["total"] = sum(int(data[name].attrs["num_samples"]) for name in self._finished)

    def ensure_attr(self, name: str, value: dict[str, Any]) -> None:
        """Store `value` as /data attr `name`, or refuse if the file already holds another."""
        data = self._file["data"]
        if name not in data.attrs:
            data.attrs[name] = json.dumps(value)
            return
        self._check_same(json.loads(data.attrs[name]), value)

    def _check_same(self, existing: dict[str, Any], value: dict[str, Any]) -> None:
        if existing != value:
            keys = sorted(k for k in existing.keys() | value.keys() if existing.get(k) != value.get(k))
            details = "; ".join(f"{k}: file has {existing.get(k)!r}, asked {value.get(k)!r}" for k in keys)
            raise DatasetError(
                f"{self.path} holds a different collection ({details}): "
                "use another --out file, or the same settings to resume it."
            )

    # ------------------------------------------------------------------ state
    def done_indices(self) -> set[int]:
        """Episode indices already finished: written, or rejected by --only-success."""
        return {demo_index(n) for n in self._finished} | self._rejected

    @property
    def num_demos(self) -> int:
        return len(self._finished)

    # ---------------------------------------------------------------- writing
    def write(self, index: int, episode: Episode) -> None:
        """Write episode `index` and make it durable (flush + fsync).

        Free space is checked first: HDF5 can crash on a failed write, so a full
        disk is refused before anything is written.
        """
        free = shutil.disk_usage(self.path.parent).free
        needed = episode.nbytes + _SPACE_MARGIN
        if free < needed:
            raise DatasetError(
                f"Not enough free disk space to write episode {index} to {self.path} (it needs up to "
                f"{needed / 2**20:.1f} MiB, {free / 2**20:.1f} MiB are free); the {self.num_demos} episodes "
                "finished before it are intact. Free disk space, then rerun the same command to resume."
            )
        try:
            self._write(index, episode)
            finished = sorted([*self._finished, demo_name(index)], key=demo_index)
            self._update_masks(finished)
            data = self._file["data"]
            data.attrs["total"] = int(data.attrs["total"]) + episode.num_samples
            self._sync()
            self._finished = finished
        except OSError as error:
            raise DatasetError(
                f"Could not write episode {index} to {self.path} ({error}); the {self.num_demos} episodes "
                "finished before it are intact. Free disk space, then rerun the same command to resume."
            ) from None

    def reject(self, index: int) -> None:
        data = self._file["data"]
        self._rejected.add(index)
        data.attrs["rejected"] = json.dumps(sorted(self._rejected))
        self._sync()

    def _write(self, index: int, episode: Episode) -> None:
        group = self._file["data"].create_group(demo_name(index))
        for name, value in (
            ("actions", episode.actions),
            ("executed_actions", episode.executed_actions),
            ("states", episode.states),
            ("rewards", episode.rewards),
            ("dones", episode.dones),
            ("success", episode.success),
            ("obs/proprio", episode.proprio),
            ("obs/touch", episode.touch),
            ("obs/state", episode.expert_state),
        ):
            group.create_dataset(name, data=value)
        for camera, frames in episode.images.items():
            group.create_dataset(
                image_key(camera), data=frames, chunks=(1, *frames.shape[1:]), **self._filters
            )
        for key, value in episode.attrs.items():
            group.attrs[key] = value
        group.attrs["seed"] = episode.seed
        group.attrs["episode_success"] = episode.episode_success
        group.attrs["goal_achieved_steps"] = episode.goal_achieved_steps
        group.attrs["num_samples"] = episode.num_samples  # last: marks the episode finished

    def _update_masks(self, demos: list[str]) -> None:
        mask = self._file.require_group("mask")
        for split in ("train", "valid"):
            if split in mask:
                del mask[split]
            names = [n for n in demos if is_valid_episode(demo_index(n)) == (split == "valid")]
            mask.create_dataset(split, data=np.array(names, dtype="S"))

    def _sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.id.get_vfd_handle())

    def close(self) -> None:
        """Settle what an interrupt may have cut short, store normalisation statistics over the train demos, then
        close.

        A Ctrl-C can land inside `write` after the episode is complete on disk but before the masks or the
        writer's count include it: the file is the truth, so `done_indices()` after `close()` counts it.
        """
        if not self._file.id.valid:
            return
        try:
            finished = self._finished
            self._read_finished()
            if self._finished != finished:
                self._update_masks(self._finished)
            train = split_demos(self._file, "train")
            if train and stored_stats(self._file, train) is None:
                write_stats(self._file, compute_stats(self._file, train), train)
            self._sync()
        except OSError:
            pass  # disk full: the finished episodes are already durable
        finally:
            self._file.close()

    def __enter__(self) -> DemoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_episode(file: h5py.File, name: str, cameras: Iterable[str] | None = None) -> Episode:
    """Episode `name` from an open dataset; only the images of `cameras` (default: all stored)."""
    group = file[f"data/{name}"]
    stored = read_env_args(file)["cameras"]
    cameras = stored if cameras is None else list(cameras)
    return Episode(
        seed=int(group.attrs["seed"]),
        actions=group["actions"][()],
        executed_actions=group["executed_actions"][()],
        states=group["states"][()],
        images={camera: group[image_key(camera)][()] for camera in cameras},
        proprio=group["obs/proprio"][()],
        touch=group["obs/touch"][()],
        expert_state=group["obs/state"][()],
        rewards=group["rewards"][()],
        dones=group["dones"][()],
        success=group["success"][()],
        episode_success=bool(group.attrs["episode_success"]),
        goal_achieved_steps=int(group.attrs["goal_achieved_steps"]),
        attrs={key: group.attrs[key] for key in ("source", "action_noise", "beta") if key in group.attrs},
    )
