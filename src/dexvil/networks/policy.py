"""`StudentPolicy` (a trained network that acts in a `VisualHandEnv`) and run checkpoints.

A run folder holds `config.json` (model, observation and training settings, and
the dataset's env_args), `metrics.jsonl`, and `checkpoint/` with
`model.safetensors` (weights and normalisation buffers), `optimizer.pt` and
`trainer.pt` (read with `torch.load(weights_only=True)`). A checkpoint is
written beside the old one and swapped in, so an interruption leaves one intact.
"""

from __future__ import annotations

import importlib
import itertools
import pickle
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch.nn.utils.fusion import fuse_conv_bn_eval

from dexvil.core.config import MODELS, CheckpointError, ConfigError, RunConfig, read_run_config
from dexvil.core.encoders import ENCODERS
from dexvil.networks.models import FrameStudent

CHECKPOINT = "checkpoint"


def save_checkpoint(run: Path, model: torch.nn.Module, optimizer: torch.optim.Optimizer | None, trainer: dict) -> None:
    """Write checkpoint/ (model, optimizer, trainer state) atomically enough: build, then swap.

    `optimizer` None (a model fitted in closed form) stores an empty optimizer state.
    """
    run = Path(run)
    fresh, final, old = run / f".{CHECKPOINT}.new", run / CHECKPOINT, run / f".{CHECKPOINT}.old"
    shutil.rmtree(fresh, ignore_errors=True)
    fresh.mkdir(parents=True)
    save_file({k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()},
              str(fresh / "model.safetensors"))
    torch.save({} if optimizer is None else optimizer.state_dict(), fresh / "optimizer.pt")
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


def build_model(config: Any) -> torch.nn.Module:
    """A fresh network of the registered model type that `config` belongs to."""
    return MODELS.get(config.type).build(config)


def load_model(run: Path, device: str | torch.device = "cpu") -> tuple[RunConfig, torch.nn.Module]:
    """The run's config and its latest checkpoint's network (of the model type its config.json names)."""
    config = read_run_config(run)
    model = build_model(config.model)
    path = checkpoint_dir(run) / "model.safetensors"
    try:
        weights = load_file(str(path))
    except (SafetensorError, OSError) as error:
        raise CheckpointError(f"{path} is not a readable safetensors file ({error}): the checkpoint is corrupt; "
                              "retrain the run, or restore the file.") from None
    try:
        model.load_state_dict(weights)
    except RuntimeError as error:
        raise CheckpointError(f"{path} does not fit the run's config.json ({error}).") from None
    return config, model.to(device)


def load_encoder(model: torch.nn.Module, run: Path) -> None:
    """Copy the frame encoder of `run`'s latest checkpoint into `model` (and its feature layer, where both have
    one), for a new run that starts from another's trained encoder (`--init-encoder`)."""
    _, source = load_model(run)
    parts = [name for name in ("encoder", "features") if hasattr(model, name) and hasattr(source, name)]
    for name in parts:
        try:
            getattr(model, name).load_state_dict(getattr(source, name).state_dict())
        except RuntimeError:
            raise ConfigError(f"--init-encoder {run}: its {name} ({source.config.type}, {source.config.image_size}² "
                              f"frames) does not fit this run's ({model.config.type}, {model.config.image_size}²): "
                              "name a run with the same encoder, channels, frames, fusion and frame size.") from None


def load_training_state(run: Path) -> tuple[dict, dict]:
    """(optimizer state, trainer state) of the latest checkpoint, read weights-only."""
    folder = checkpoint_dir(run)
    states = []
    for name in ("optimizer.pt", "trainer.pt"):
        try:
            states.append(torch.load(folder / name, weights_only=True))
        except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as error:
            raise CheckpointError(f"{folder / name} is not a readable weights-only checkpoint "
                                  f"({type(error).__name__}: {str(error).splitlines()[0]}): it is corrupt; "
                                  "restore it, or train the run again without --resume.") from None
    return states[0], states[1]


class StudentPolicy:
    """Acts with a trained policy class on env observations (CPU inference, one thread in workers).

    Any registered policy class acts through `model.encode` and `model.actions` (a chunk of `model.horizon`
    actions; the paper's network: one, its mean). A chunk is executed by receding horizon (its first
    `action_steps` actions, then a new chunk) or, where the config's `ensemble` m > 0, by temporal
    ensembling (ACT's: a chunk at every step, and each step's action the average of every chunk's action for
    it, weighted exp(−m·i) from the oldest, i = 0).

    With late fusion the student encodes only the newest frame of each observation: it keeps the features of
    the last frames it encoded and reuses them when they are the observation's older frames (compared pixel
    for pixel, so a reset or a new seed without `reset()` never reuses a stale frame), with batch-norm folded
    into the convolutions (a snapshot of the weights: make a new policy after training further);
    `cache_frames=False` encodes the whole stack each time. Touch is binarised here (raw > 0, as the env's
    binary mode), so the student acts the same in an env that reports raw touch values (DAgger's recorder).
    A policy class that samples (diffusion) draws from a generator reset with every episode, so an episode
    depends on its seed alone.
    """

    def __init__(self, model: torch.nn.Module, cache_frames: bool = True) -> None:
        self.model = model.eval()
        self.device = next(itertools.chain(model.parameters(), model.buffers()), torch.zeros(())).device
        config = model.config
        self.cache_frames = cache_frames and isinstance(model, FrameStudent) and config.fusion == "late"
        self._encoder = _fold_batch_norm(model.encoder) if self.cache_frames else None
        self.action_steps = getattr(config, "action_steps", 1)
        self.ensemble = getattr(config, "ensemble", 0.0)
        self.reset()

    @classmethod
    def load(cls, run: Path) -> StudentPolicy:
        return cls(load_model(run)[1])

    @classmethod
    def snapshot(cls, model: torch.nn.Module) -> StudentPolicy:
        """A student acting with a CPU fp32 copy of `model`'s current weights (training may go on)."""
        copy = build_model(model.config)
        copy.load_state_dict({k: v.detach().float().cpu() for k, v in model.state_dict().items()})
        return cls(copy)

    def reset(self) -> None:
        """Forget the cached frames and the planned actions (a new episode)."""
        self._frames: np.ndarray | None = None
        self._features: torch.Tensor | None = None
        self._planned: list[np.ndarray] = []  # receding horizon: the rest of the current chunk
        self._chunks: list[np.ndarray] = []  # temporal ensembling: each chunk's actions from this step on
        if hasattr(self.model, "generator"):
            self.model.generator.manual_seed(0)

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        if self.ensemble > 0:
            self._chunks = [chunk[1:] for chunk in self._chunks if len(chunk) > 1]
            self._chunks.append(self._chunk(obs))
            now = np.stack([chunk[0] for chunk in self._chunks])  # oldest chunk first
            weights = np.exp(-self.ensemble * np.arange(len(now)))
            return (weights @ now / weights.sum()).astype(np.float32)
        if not self._planned:
            self._planned = list(self._chunk(obs)[: self.action_steps])
        return self._planned.pop(0)

    def _chunk(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """The model's chunk (horizon, A) for one observation."""
        # One observation: a single thread beats several that spin beside the renderer's (benchmarks page).
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            if self.cache_frames:
                return self._chunk_on_new_frame(obs)
            return self.chunk_batch({key: value[None] for key, value in obs.items() if key != "state"})[0]
        finally:
            torch.set_num_threads(threads)

    @torch.inference_mode()
    def _chunk_on_new_frame(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        rgb = np.asarray(obs["rgb"])
        if self._frames is not None and np.array_equal(self._frames[1:], rgb[:-1]):
            features = torch.cat([self._features[1:], self._encode(rgb[-1:])])
        else:
            features = self._encode(rgb)
        self._frames, self._features = rgb.copy(), features
        proprio, touch = self._side_inputs({key: obs[key][None] for key in ("proprio", "touch") if key in obs})
        return self.model.actions(features[None], proprio, touch).float().cpu().numpy()[0]

    def _encode(self, frames: np.ndarray) -> torch.Tensor:
        images = self.model.to_images(torch.as_tensor(frames, device=self.device))
        return self._encoder(images).reshape(len(frames), -1)

    def _side_inputs(self, obs: Mapping[str, np.ndarray]) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """(proprio, binarised touch) as tensors on the model's device (None where absent)."""
        proprio, touch = obs.get("proprio"), obs.get("touch")
        return (None if proprio is None else torch.as_tensor(np.asarray(proprio), device=self.device),
                None if touch is None else (torch.as_tensor(np.asarray(touch), device=self.device) > 0).float())

    def act_batch(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """The first action of each chunk (B, A) of a batch of observations (no chunk is kept)."""
        return self.chunk_batch(obs)[:, 0]

    @torch.inference_mode()
    def chunk_batch(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """The chunks (B, horizon, A) of a batch of observations, each frame stack encoded in full (no cache);
        a model without `actions` (a plug-in's) gives its one action per observation (B, 1, A)."""
        rgb = torch.as_tensor(np.asarray(obs["rgb"]), device=self.device)
        proprio, touch = self._side_inputs(obs)
        if hasattr(self.model, "actions"):
            return self.model.actions(self.model.encode(rgb), proprio, touch).float().cpu().numpy()
        return self.model.unnormalise_action(self.model(rgb, proprio, touch).float()).cpu().numpy()[:, None]

    # Sent to worker processes as config + arrays (no pickled modules).
    def __getstate__(self) -> dict[str, Any]:
        state = {k: v.detach().cpu().numpy() for k, v in self.model.state_dict().items()}
        config = self.model.config
        return {"type": config.type, "config": config.as_dict(), "state": state, "cache_frames": self.cache_frames,
                "imports": _defining_modules(self.model)}

    def __setstate__(self, values: dict[str, Any]) -> None:
        torch.set_num_threads(1)  # one process per worker: threads would only contend
        for module in values["imports"]:
            importlib.import_module(module)  # registers plug-in model types and encoders in a fresh worker
        model = build_model(MODELS.get(values["type"]).config.from_dict(values["config"]))
        model.load_state_dict({k: torch.from_numpy(v) for k, v in values["state"].items()})
        self.__init__(model, values["cache_frames"])


def _defining_modules(model: torch.nn.Module) -> list[str]:
    """The modules a worker imports so that its registries know `model`'s type and encoder (plug-ins too)."""
    modules = {type(model).__module__, type(model.config).__module__}
    encoder = getattr(model.config, "encoder", None)
    if encoder is not None:
        build = ENCODERS.get(encoder).build
        modules.add(build.partition(":")[0] if isinstance(build, str) else build.__module__)
    return sorted(module for module in modules if module != "__main__")


def _fold_batch_norm(encoder: torch.nn.Module) -> torch.nn.Module:
    """A copy of a sequential encoder with each batch-norm folded into the convolution before it
    (another encoder module is used as it is).

    In eval mode the outputs are the same (to float rounding); acting skips four
    batch-norm passes per frame.
    """
    if not isinstance(encoder, torch.nn.Sequential):
        return encoder.eval()
    layers: list[torch.nn.Module] = []
    for layer in encoder:
        if isinstance(layer, torch.nn.BatchNorm2d) and layers and isinstance(layers[-1], torch.nn.Conv2d):
            layers[-1] = fuse_conv_bn_eval(layers[-1], layer)
        else:
            layers.append(layer)
    return torch.nn.Sequential(*layers).eval()
