"""`StudentPolicy` (a trained `VisuomotorPolicy` that acts in a `VisualHandEnv`) and run checkpoints.

A run folder holds `config.json` (model, observation and training settings, and
the dataset's env_args), `metrics.jsonl`, and `checkpoint/` with
`model.safetensors` (weights and normalisation buffers), `optimizer.pt` and
`trainer.pt` (read with `torch.load(weights_only=True)`). A checkpoint is
written beside the old one and swapped in, so an interruption leaves one intact.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from dexvil.errors import DexvilError
from dexvil.models import ModelConfig, VisuomotorPolicy
from dexvil.rollout import EnvConfig

CHECKPOINT = "checkpoint"
RUN_FORMAT = "dexvil-run-v1"


class CheckpointError(DexvilError):
    """A run folder is missing, incomplete, or does not fit what it is used with."""


@dataclass(frozen=True)
class RunConfig:
    """What a run was trained on and with (config.json)."""

    model: ModelConfig
    env: EnvConfig
    """How to make the env the student acts in (task, camera, size, frames, touch)."""
    dataset_env_args: dict
    train: dict

    def as_dict(self) -> dict:
        return {"format": RUN_FORMAT, "model": self.model.as_dict(), "env": vars(self.env),
                "dataset_env_args": self.dataset_env_args, "train": self.train}

    @classmethod
    def from_dict(cls, values: dict) -> RunConfig:
        return cls(model=ModelConfig.from_dict(values["model"]), env=EnvConfig(**values["env"]),
                   dataset_env_args=values["dataset_env_args"], train=values["train"])


def write_run_config(run: Path, config: RunConfig) -> None:
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.json").write_text(json.dumps(config.as_dict(), indent=2) + "\n")


def read_run_config(run: Path) -> RunConfig:
    path = Path(run) / "config.json"
    if not path.is_file():
        raise CheckpointError(f"{run} is not a dexvil run: it has no config.json (train one with `dexvil train`).")
    values = json.loads(path.read_text())
    if values.get("format") != RUN_FORMAT:
        raise CheckpointError(f"{path} is not a {RUN_FORMAT} run config.")
    return RunConfig.from_dict(values)


def save_checkpoint(run: Path, model: VisuomotorPolicy, optimizer: torch.optim.Optimizer, trainer: dict) -> None:
    """Write checkpoint/ (model, optimizer, trainer state) atomically enough: build, then swap."""
    run = Path(run)
    fresh, final, old = run / f".{CHECKPOINT}.new", run / CHECKPOINT, run / f".{CHECKPOINT}.old"
    shutil.rmtree(fresh, ignore_errors=True)
    fresh.mkdir(parents=True)
    save_file({k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()},
              str(fresh / "model.safetensors"))
    torch.save(optimizer.state_dict(), fresh / "optimizer.pt")
    torch.save(trainer, fresh / "trainer.pt")
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        final.rename(old)
    fresh.rename(final)
    shutil.rmtree(old, ignore_errors=True)


def has_checkpoint(run: Path) -> bool:
    try:
        checkpoint_dir(run)
    except CheckpointError:
        return False
    return True


def checkpoint_dir(run: Path) -> Path:
    """The run's latest complete checkpoint (the previous one if a swap was interrupted)."""
    run = Path(run)
    for candidate in (run / CHECKPOINT, run / f".{CHECKPOINT}.old"):
        if (candidate / "trainer.pt").is_file():
            return candidate
    raise CheckpointError(f"{run} has no checkpoint yet: train it (or it was interrupted before its first epoch).")


def load_model(run: Path, device: str | torch.device = "cpu") -> tuple[RunConfig, VisuomotorPolicy]:
    config = read_run_config(run)
    model = VisuomotorPolicy(config.model)
    path = checkpoint_dir(run) / "model.safetensors"
    try:
        model.load_state_dict(load_file(str(path)))
    except (RuntimeError, OSError) as error:
        raise CheckpointError(f"{path} does not fit the run's config.json ({error}).") from None
    return config, model.to(device)


def load_training_state(run: Path) -> tuple[dict, dict]:
    """(optimizer state, trainer state) of the latest checkpoint, read weights-only."""
    folder = checkpoint_dir(run)
    return (torch.load(folder / "optimizer.pt", weights_only=True),
            torch.load(folder / "trainer.pt", weights_only=True))


class StudentPolicy:
    """Acts with the model's mean action on env observations (CPU inference, one thread in workers).

    Touch is binarised here (raw > 0, as the env's binary mode), so the student
    acts the same in an env that reports raw touch values (DAgger's recorder).
    """

    def __init__(self, model: VisuomotorPolicy) -> None:
        self.model = model.eval()
        self.device = next(model.parameters()).device

    @classmethod
    def load(cls, run: Path) -> StudentPolicy:
        return cls(load_model(run)[1])

    def reset(self) -> None:
        """The network is feed-forward over its frame stack: nothing to reset."""

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        # One observation: a single thread is faster than several that spin beside the renderer's (measured 4×).
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            return self.act_batch({key: value[None] for key, value in obs.items() if key != "state"})[0]
        finally:
            torch.set_num_threads(threads)

    @torch.inference_mode()
    def act_batch(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        tensors = {key: torch.as_tensor(np.asarray(value), device=self.device) for key, value in obs.items()}
        touch = tensors.get("touch")
        mean = self.model(tensors["rgb"], tensors.get("proprio"), None if touch is None else (touch > 0).float())
        return self.model.unnormalise_action(mean.float()).cpu().numpy()

    # Sent to worker processes as config + arrays (no pickled modules).
    def __getstate__(self) -> dict[str, Any]:
        state = {k: v.detach().cpu().numpy() for k, v in self.model.state_dict().items()}
        return {"config": self.model.config.as_dict(), "state": state}

    def __setstate__(self, values: dict[str, Any]) -> None:
        torch.set_num_threads(1)  # one process per worker: threads would only contend
        model = VisuomotorPolicy(ModelConfig.from_dict(values["config"]))
        model.load_state_dict({k: torch.from_numpy(v) for k, v in values["state"].items()})
        self.__init__(model)
