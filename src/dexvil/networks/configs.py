"""The options and configs of the built-in chunking policy classes, as plain dataclasses (light: the CLI
builds `--policy`'s flags from them without importing torch).

A field's docstring is its `--help` text; fields of the same name in two classes mean the same thing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from dexvil.core.choices import Prediction
from dexvil.core.choices import check as check_choice
from dexvil.core.config import ObservationConfig
from dexvil.core.errors import ConfigError


@dataclass(frozen=True)
class ChunkOptions:
    """A policy that predicts chunks of actions, executed by receding horizon."""

    horizon: int = 16
    """diffusion, act: actions per predicted chunk (the dataset pads chunks at an episode's end)"""
    action_steps: int | None = None
    """diffusion, act: actions executed from each chunk before the next is predicted (receding horizon;
    default: half the horizon)"""

    def __post_init__(self) -> None:
        if self.action_steps is None:
            object.__setattr__(self, "action_steps", max(1, self.horizon // 2))
        if self.horizon < 1 or not 1 <= self.action_steps <= self.horizon:
            raise ConfigError(f"A chunk needs horizon ≥ 1 and 1 ≤ action_steps ≤ horizon, got horizon "
                              f"{self.horizon}, action_steps {self.action_steps}.")


@dataclass(frozen=True)
class DiffusionOptions(ChunkOptions):
    """Diffusion policy (Chi et al., RSS 2023): DDPM training over action chunks, DDIM sampling."""

    train_timesteps: int = 100
    """diffusion: noise levels in training (DDPM, squared-cosine schedule)"""
    inference_steps: int = 10
    """diffusion: DDIM denoising steps when acting"""
    down_dims: tuple[int, ...] = (64, 128, 256)
    """diffusion: channels of the 1-D U-Net's levels (Chi et al.'s 256, 512, 1024 is 16× the compute)"""
    kernel_size: int = 5
    """diffusion: temporal kernel of the U-Net's convolutions"""
    prediction: Prediction = "sample"
    """diffusion: what the U-Net learns to predict from a noisy chunk: sample, the clean chunk (3D Diffusion
    Policy's choice), or epsilon, its noise (Chi et al.'s; in 200 epochs on door's 10 demonstrations it never
    succeeded here: docs/results/few-demo-study/)"""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice(Prediction, self.prediction, "diffusion objective (--prediction)")
        if not 1 <= self.inference_steps <= self.train_timesteps:
            raise ConfigError(f"--inference-steps must be between 1 and --train-timesteps ({self.train_timesteps}), "
                              f"got {self.inference_steps}.")
        if any(dim % 8 for dim in self.down_dims) or not self.down_dims:
            raise ConfigError(f"--down-dims must be multiples of 8 (group norm of 8 groups), got {self.down_dims}.")
        halvings = 2 ** (len(self.down_dims) - 1)
        if self.horizon % halvings:
            raise ConfigError(f"--horizon {self.horizon} must be a multiple of {halvings}: the U-Net halves it "
                              f"{len(self.down_dims) - 1} times (one fewer than --down-dims has levels).")


@dataclass(frozen=True)
class DiffusionConfig(DiffusionOptions, ObservationConfig):
    """A `DiffusionPolicy`: the shared observation encoder, then the U-Net (stored in config.json)."""

    type: ClassVar[str] = "diffusion"

    def __post_init__(self) -> None:
        ObservationConfig.__post_init__(self)
        DiffusionOptions.__post_init__(self)

    @classmethod
    def from_dict(cls, values: dict) -> DiffusionConfig:
        # A run stored before `prediction` existed learned the noise, whatever the default is now.
        return super().from_dict({"prediction": "epsilon", **values, "down_dims": tuple(values["down_dims"])})


@dataclass(frozen=True)
class ChunkingOptions(ChunkOptions):
    """Action chunking with a transformer (ACT, Zhao et al., RSS 2023), without its CVAE."""

    ensemble: float = 0.01
    """act: temporal ensembling's weight decay m (ACT's exp(-m·i), oldest prediction first): a chunk at every
    step, each step's action the weighted average of every chunk's action for it; 0: receding horizon"""
    dim_model: int = 256
    """act: the transformer's model width"""
    n_heads: int = 8
    """act: attention heads"""
    encoder_layers: int = 4
    """act: transformer encoder layers over the frame, proprio and touch tokens"""
    decoder_layers: int = 1
    """act: decoder layers (ACT's code used only the first of its 7)"""
    dim_feedforward: int = 1024
    """act: feed-forward width of each layer"""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.ensemble < 0:
            raise ConfigError(f"--ensemble is a decay rate, at least 0, got {self.ensemble}.")
        if self.dim_model % self.n_heads:
            raise ConfigError(f"--dim-model {self.dim_model} must be a multiple of --n-heads {self.n_heads}.")


@dataclass(frozen=True)
class ChunkingConfig(ChunkingOptions, ObservationConfig):
    """A `ChunkingTransformer`: the shared per-frame encoder, one token per frame (stored in config.json)."""

    type: ClassVar[str] = "act"

    def __post_init__(self) -> None:
        ObservationConfig.__post_init__(self)
        ChunkingOptions.__post_init__(self)
