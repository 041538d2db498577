"""The options of the commands that make and score data (collect, render, eval, experts eval), as plain
dataclasses: light to import (no torch, no MuJoCo), so the CLI builds their flags from them before `--gl`
reaches MuJoCo. Each field's docstring is its `--help` text (see `dexvil.cli_args` for the metadata)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from dexvil.choices import Compression, Quality
from dexvil.config import EnvConfig
from dexvil.experts.manifest import DEFAULT_VARIANT
from dexvil.shifts import Level, parse_factors
from dexvil.tasks import FRAME_SIZE, get_task

_TASKS = "dexvil.tasks:task_names"
_VARIANTS = "dexvil.experts.manifest:expert_variants"
_WORKERS = {"parse": "workers"}


@dataclass(frozen=True)
class CollectConfig:
    """Expert demonstrations into an HDF5 dataset (parallel, resumable)."""

    task: str = field(metadata={"choices_from": _TASKS})
    """task to collect"""
    episodes: int
    """episodes to roll out; episode i uses seed+i"""
    out: Path
    """HDF5 file to write (an existing one is resumed)"""
    cameras: tuple[str, ...] = field(default=("vil_camera",), metadata={"flag": "camera", "repeat": True})
    """camera to record (repeatable; the first is the student's)"""
    size: int = FRAME_SIZE
    """image size in pixels (the paper's 128)"""
    quality: Quality = "fast"
    """fast: no shadows, reflections or multisampling (11-17× faster); paper: MuJoCo's defaults"""
    workers: int = field(default=1, metadata=_WORKERS)
    """parallel worker processes, one env each: a number, or auto for this machine's cores"""
    seed: int = 0
    """seed of episode 0"""
    action_noise: float = 0.0
    """std of Gaussian noise added to executed actions, in [-1, 1] units (labels stay clean)"""
    only_success: bool = False
    """keep only episodes the expert solved"""
    variant: str = field(default=DEFAULT_VARIANT, metadata={"choices_from": _VARIANTS})
    """expert variant: hand_dapg (DAPG's policies), hand_vil (the same weights from hand_vil), hand_vil_cp
    (hand_vil's other checkpoints)"""
    compression: Compression = "gzip"
    """frame compression in the HDF5 file"""
    randomize: str = ""
    """visual shifts drawn in every episode (domain randomisation; the expert reads the state, so its actions do
    not change), comma-separated (dexvil.shifts: lighting, camera_pose, fov, table_color, table_texture,
    object_color, background, distractors, or all)"""
    randomize_level: Level = "easy"
    """how far the randomised shifts go"""

    def env_config(self) -> EnvConfig:
        # Touch is stored raw (binary = raw > 0 is derived when reading); frames are stacked when reading.
        return EnvConfig(task=self.task, camera=self.cameras[0], size=self.size, frames=1, touch="raw",
                         quality=self.quality, shift=parse_factors(self.randomize),
                         shift_level=self.randomize_level)

    def env_args(self) -> dict:
        return {"task": self.task, "cameras": list(self.cameras), "size": self.size, "quality": self.quality,
                "horizon": get_task(self.task).horizon, "touch": "raw"}

    def collection_args(self) -> dict:
        randomized = {"randomize": self.randomize, "randomize_level": self.randomize_level} if self.randomize else {}
        return {"seed": self.seed, "expert": self.variant, "action_noise": self.action_noise,
                "only_success": self.only_success, **randomized}


@dataclass(frozen=True)
class RenderOptions:
    """A dataset's sim states re-rendered from other cameras or at another size."""

    dataset: Path
    """HDF5 dataset to read"""
    out: Path
    """HDF5 file to write (an existing one is resumed)"""
    cameras: tuple[str, ...] = field(metadata={"flag": "camera", "repeat": True})
    """camera to render (repeatable)"""
    size: int = FRAME_SIZE
    """image size in pixels (the paper's 128)"""
    quality: Quality = "fast"
    """fast: no shadows, reflections or multisampling (11-17× faster); paper: MuJoCo's defaults"""
    workers: int = field(default=1, metadata=_WORKERS)
    """parallel worker processes, one env each: a number, or auto for this machine's cores"""
    compression: Compression = "gzip"
    """frame compression in the HDF5 file"""


@dataclass(frozen=True)
class EvalOptions:
    """A trained run's student on held-out seeds."""

    run: Path = field(metadata={"positional": True})
    """run folder from `dexvil train`"""
    episodes: int = 100
    """held-out episodes"""
    workers: int = field(default=1, metadata=_WORKERS)
    """parallel worker processes: a number, or auto for this machine's cores"""
    seed: int = 10000
    """first seed (the validation range starts at 10000; dexvil.protocol)"""
    shift: str = ""
    """visual shifts drawn at each reset, the physics unchanged, comma-separated (dexvil.shifts: lighting,
    camera_pose, fov, table_color, table_texture, object_color, background, distractors, or all)"""
    level: Level = "easy"
    """how far the shifts go"""
    video: Path | None = None
    """write an MP4/GIF: the student's camera beside a third-person view"""
    video_episodes: int = 3
    """episodes in the video"""


@dataclass(frozen=True)
class ExpertEvalOptions:
    """A compact-state expert's success rate (no rendering)."""

    task: str = field(metadata={"choices_from": _TASKS})
    """task to evaluate on"""
    variant: str = field(default=DEFAULT_VARIANT, metadata={"choices_from": _VARIANTS})
    """expert variant: hand_dapg (DAPG's policies), hand_vil (the same weights from hand_vil), hand_vil_cp
    (hand_vil's other checkpoints)"""
    source: str | None = None
    """base URL or folder laid out like shared/experts/ to fetch from (default: $DEXVIL_EXPERTS_URL, else the
    public URLs)"""
    episodes: int = 50
    """number of episodes"""
    workers: int = field(default=1, metadata=_WORKERS)
    """parallel worker processes: a number, or auto for this machine's cores"""
    seed: int = 0
    """seed of the first episode; episode i uses seed+i"""
    horizon: int | None = None
    """episode length in steps (default: the task's)"""
