"""`DemoDataset`: training samples from a dexvil HDF5 dataset, frame stacks built from indices.

All frames of a split are read once into one uint8 array (or one uint8 tensor
on a device); a sample's stack is frames (t-2, t-1, t), clamped at its
episode's start, gathered by index, never stored three times. `frame_batch`
gives a batch's distinct frames once, with its stacks as rows into them, so a
late-fusion network encodes each frame once; `window_order` keeps runs of
consecutive steps together in an epoch so that a batch's stacks share frames.
"""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np
import torch

from dexvil.core.choices import Sampler, TouchMode
from dexvil.core.choices import check as check_choice
from dexvil.core.errors import ConfigError
from dexvil.data.hdf5 import (
    DatasetError,
    compute_stats,
    episode_lengths,
    image_key,
    open_hdf5,
    read_env_args,
    split_demos,
    stored_stats,
    write_stats,
)


def frame_stack_indices(episode_lengths: list[int], frames: int) -> np.ndarray:
    """(N, frames) rows into the concatenated frames: t-frames+1 … t, clamped at each episode's start."""
    if frames < 1:
        raise ConfigError(f"A frame stack needs at least 1 frame, got {frames}.")
    starts = np.repeat(np.cumsum([0, *episode_lengths[:-1]]), episode_lengths)
    rows = np.arange(len(starts))
    offsets = np.arange(-(frames - 1), 1)
    return np.maximum(rows[:, None] + offsets[None, :], starts[:, None])


def check_sampler(sampler: str, window: int, episode_lengths: list[int], path: Path) -> None:
    """Refuse an unknown sampler, a window under 1 step, or windows longer than the shortest episode."""
    check_choice(Sampler, sampler, "sampler")
    if window < 1:
        raise ConfigError(f"The sampler's window must be at least 1 step, got --window {window}.")
    shortest = min(episode_lengths, default=window)  # no episodes: the dataset's own error says so
    if sampler == "windows" and window > shortest:
        raise DatasetError(
            f"The window of {window} steps is longer than {path}'s shortest episode ({shortest} steps): "
            f"choose --window {shortest} or less, or --sampler iid."
        )


def window_order(episode_lengths: list[int], window: int, generator: torch.Generator) -> torch.Tensor:
    """A permutation of all samples made of shuffled runs of `window` consecutive steps of one episode.

    Each episode is cut into runs at a random phase (so the cuts move between
    epochs; the runs at its two ends may be shorter); every sample appears once.
    """
    runs = []
    start = 0
    for length in episode_lengths:
        phase = int(torch.randint(window, (1,), generator=generator))
        cuts = sorted({0, length, *range(phase, length, window)})
        runs += [torch.arange(start + a, start + b) for a, b in pairwise(cuts)]
        start += length
    return torch.cat([runs[i] for i in torch.randperm(len(runs), generator=generator)])


def sample_order(data: DemoDataset, sampler: str, window: int, generator: torch.Generator) -> torch.Tensor:
    """One epoch's order of `data`'s samples: i.i.d. (a permutation) or runs of `window` steps."""
    check_sampler(sampler, window, data.episode_lengths, data.path)
    if sampler == "iid":
        return torch.randperm(len(data), generator=generator)
    return window_order(data.episode_lengths, window, generator)


class DemoDataset(torch.utils.data.Dataset):
    """Dict samples: `rgb` (frames, H, W, 3) uint8, `proprio`, `touch`, `action` (float32).

    `split` is "train", "valid" or "all"; `touch` is "binary" (contact on/off,
    as the env gives it), "raw" or "off"; `device` keeps every array there
    (e.g. "cuda"), so `batch(indices)` gathers batches without copies from the
    host. `stats` are the train split's proprio and action mean/std, stored in
    the file when first computed.
    """

    def __init__(
        self,
        path: Path,
        *,
        frames: int = 3,
        split: str = "train",
        camera: str | None = None,
        touch: str = "binary",
        device: str | torch.device | None = None,
    ) -> None:
        check_choice(TouchMode, touch, "touch mode")
        self.path = Path(path)
        with open_hdf5(self.path) as file:
            self.env_args = read_env_args(file)
            cameras = self.env_args["cameras"]
            self.camera = camera or cameras[0]
            if self.camera not in cameras:
                raise DatasetError(f"{self.path} has no {self.camera!r} images: it holds {', '.join(cameras)}.")
            self.demos = split_demos(file, split)
            if not self.demos:
                raise DatasetError(
                    f"{self.path} has no {split!r} episodes (episode i is validation when i % 10 == 9): "
                    "collect more episodes or use split='all'."
                )
            train = split_demos(file, "train") or self.demos
            stats = stored_stats(file, train)
            lengths = episode_lengths(file, split)
            arrays = self._read(file, lengths)
        if stats is None:
            with open_hdf5(self.path) as file:
                stats = compute_stats(file, train)
            self._store_stats(stats, train)
        self.stats = stats
        self.episode_lengths = lengths
        self.touch_mode = touch
        if touch == "binary":
            arrays["touch"] = (arrays["touch"] > 0).astype(np.float32)
        elif touch == "off":
            del arrays["touch"]
        self.device = torch.device(device) if device is not None else torch.device("cpu")
        self._tensors = {key: torch.from_numpy(value).to(self.device) for key, value in arrays.items()}
        self._stack = torch.from_numpy(frame_stack_indices(lengths, frames)).to(self.device)
        self._episode = torch.repeat_interleave(torch.arange(len(lengths)), torch.as_tensor(lengths)).to(self.device)
        self._last = torch.repeat_interleave(torch.as_tensor(np.cumsum(lengths) - 1), torch.as_tensor(lengths))
        self._last = self._last.to(self.device)
        self.frames = frames

    def _read(self, file, lengths: list[int]) -> dict[str, np.ndarray]:
        first = file[f"data/{self.demos[0]}"]
        total = sum(lengths)
        shapes = {
            "rgb": first[image_key(self.camera)].shape[1:],
            "proprio": first["obs/proprio"].shape[1:],
            "touch": first["obs/touch"].shape[1:],
            "action": first["actions"].shape[1:],
        }
        paths = {"rgb": image_key(self.camera), "proprio": "obs/proprio", "touch": "obs/touch", "action": "actions"}
        arrays = {key: np.empty((total, *shape), np.uint8 if key == "rgb" else np.float32) for key, shape in shapes.items()}
        row = 0
        for name, length in zip(self.demos, lengths):
            group = file[f"data/{name}"]
            for key, path in paths.items():
                try:
                    group[path].read_direct(arrays[key], dest_sel=np.s_[row : row + length])
                except (OSError, TypeError, ValueError) as error:
                    raise DatasetError(
                        f"{self.path}: episode {name} is unreadable ({path}: {error}); "
                        "`dexvil dataset info` lists the broken episodes."
                    ) from None
            row += length
        return arrays

    def _store_stats(self, stats: dict[str, np.ndarray], demos: list[str]) -> None:
        try:
            with open_hdf5(self.path, "a") as file:
                write_stats(file, stats, demos)
        except (OSError, DatasetError):
            pass  # a read-only file: the statistics are recomputed next time

    def __len__(self) -> int:
        return len(self._stack)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        return {key: value[0] for key, value in self.batch(torch.as_tensor([index])).items()}

    def batch(self, indices: torch.Tensor) -> dict[str, torch.Tensor]:
        """A batch gathered where the data lives: `rgb` (B, frames, H, W, 3) uint8 and (B, ·) float32s."""
        indices = indices.to(self.device)
        return {**self._per_sample(indices), "rgb": self._tensors["rgb"][self._stack[indices]]}

    def frame_batch(self, indices: torch.Tensor, horizon: int = 1) -> dict[str, torch.Tensor]:
        """A batch whose stacks share frames: `frames` (N, H, W, 3), the distinct frames of its stacks,
        `stacks` (B, frames) long rows into them, `frame_episodes` (N,) each frame's episode, and the
        (B, ·) float32s of `batch`. `frames[stacks]` is `batch(indices)["rgb"]`.

        `horizon` > 1 adds each sample's chunk of actions t … t + horizon − 1, `actions` (B, horizon, A),
        padded past its episode's last step with that step's action (the hand holds still once it is done)."""
        indices = indices.to(self.device)
        rows, stacks = torch.unique(self._stack[indices], return_inverse=True)
        batch = {**self._per_sample(indices), "frames": self._tensors["rgb"][rows], "stacks": stacks,
                 "frame_episodes": self._episode[rows]}
        if horizon > 1:
            ahead = indices[:, None] + torch.arange(horizon, device=self.device)[None]
            batch["actions"] = self._tensors["action"][torch.minimum(ahead, self._last[indices][:, None])]
        return batch

    def _per_sample(self, indices: torch.Tensor) -> dict[str, torch.Tensor]:
        """The (B, ·) float32s of a batch: proprio, touch (unless off) and action."""
        return {key: value[indices] for key, value in self._tensors.items() if key != "rgb"}
