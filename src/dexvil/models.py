"""The student network of the paper (its Fig. 2): a CNN over camera frames, fused with proprioception and touch.

Late fusion (default) runs one CNN, shared, over each of the K frames and
concatenates their features; early fusion stacks the frames as channels. The
head predicts a Gaussian over normalised actions (mean + a learned log-std);
acting uses the mean. Normalisation statistics live in the module as buffers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

FUSIONS = ("late", "early")
LOSSES = ("nll", "mse")
_STD_FLOOR = 1e-3  # dataset std below this (a joint that never moves) is treated as this


@dataclass(frozen=True)
class ModelConfig:
    """Shapes and options of a `VisuomotorPolicy` (stored in a checkpoint's config.json)."""

    image_size: int
    proprio_dim: int
    touch_dim: int
    action_dim: int
    frames: int = 3
    fusion: str = "late"
    """late: one shared CNN per frame, features concatenated; early: frames stacked as channels."""
    use_proprio: bool = True
    use_touch: bool = True
    channels: tuple[int, ...] = (16, 32, 32, 32)
    """3×3 convolutions, each with batch-norm and ReLU, max-pooled after all but the last."""
    feature_dim: int = 200
    hidden_dim: int = 128
    """Width of the fused layer is hidden_dim + the proprio and touch sizes (the authors' 128 + p)."""
    dropout: float = 0.2
    loss: str = "nll"

    def __post_init__(self) -> None:
        if self.fusion not in FUSIONS:
            raise ValueError(f"Unknown fusion {self.fusion!r}: choose one of {', '.join(FUSIONS)}.")
        if self.loss not in LOSSES:
            raise ValueError(f"Unknown loss {self.loss!r}: choose one of {', '.join(LOSSES)}.")
        if self.frames < 1:
            raise ValueError(f"The policy needs at least 1 frame, got frames={self.frames}.")

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> ModelConfig:
        return cls(**{**values, "channels": tuple(values["channels"])})


def conv_encoder(in_channels: int, channels: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, out_channels in enumerate(channels):
        layers += [nn.Conv2d(in_channels, out_channels, 3, padding=1), nn.BatchNorm2d(out_channels), nn.ReLU()]
        if i < len(channels) - 1:
            layers.append(nn.MaxPool2d(2))
        in_channels = out_channels
    return nn.Sequential(*layers)


class VisuomotorPolicy(nn.Module):
    """rgb (B, K, H, W, 3) uint8 + proprio + touch → normalised action mean (B, A)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        frames_in = 1 if config.fusion == "late" else config.frames
        self.encoder = conv_encoder(3 * frames_in, config.channels)
        with torch.no_grad():
            probe = torch.zeros(1, 3 * frames_in, config.image_size, config.image_size)
            per_pass = self.encoder(probe).flatten(1).shape[1]
        flat = per_pass * (config.frames if config.fusion == "late" else 1)
        self.features = nn.Sequential(nn.Flatten(), nn.Dropout(config.dropout), nn.Linear(flat, config.feature_dim),
                                      nn.Tanh())
        side = config.proprio_dim * config.use_proprio + config.touch_dim * config.use_touch
        self.head = nn.Sequential(
            nn.Linear(config.feature_dim + side, config.hidden_dim + side), nn.Tanh(),
            nn.Linear(config.hidden_dim + side, config.action_dim),
        )
        self.log_std = nn.Parameter(torch.zeros(config.action_dim))
        for name, size in (("proprio", config.proprio_dim), ("action", config.action_dim)):
            self.register_buffer(f"{name}_mean", torch.zeros(size))
            self.register_buffer(f"{name}_std", torch.ones(size))

    def set_stats(self, stats: dict) -> None:
        """Normalisation from dataset statistics (proprio_mean, proprio_std, action_mean, action_std)."""
        for name in ("proprio_mean", "proprio_std", "action_mean", "action_std"):
            value = torch.as_tensor(stats[name], dtype=torch.float32)
            if name.endswith("_std"):
                value = value.clamp_min(_STD_FLOOR)
            getattr(self, name).copy_(value)

    def forward(self, rgb: torch.Tensor, proprio: torch.Tensor | None = None,
                touch: torch.Tensor | None = None) -> torch.Tensor:
        batch, frames, height, width, _ = rgb.shape
        images = rgb.permute(0, 1, 4, 2, 3).float().div_(255.0)  # (B, K, 3, H, W)
        if self.config.fusion == "late":
            images = images.reshape(batch * frames, 3, height, width)
        else:
            images = images.reshape(batch, frames * 3, height, width)
        images = images.contiguous(memory_format=torch.channels_last)
        encoded = self.encoder(images).reshape(batch, -1)
        parts = [self.features(encoded)]
        if self.config.use_proprio:
            parts.append((proprio - self.proprio_mean) / self.proprio_std)
        if self.config.use_touch:
            parts.append(touch)
        return self.head(torch.cat(parts, dim=1).to(parts[0].dtype))

    def normalise_action(self, action: torch.Tensor) -> torch.Tensor:
        return (action - self.action_mean) / self.action_std

    def unnormalise_action(self, normalised: torch.Tensor) -> torch.Tensor:
        return normalised * self.action_std + self.action_mean

    def loss(self, mean: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Gaussian negative log-likelihood with the learned log-std (the authors'), or MSE; per sample, averaged."""
        target = self.normalise_action(action)
        if self.config.loss == "mse":
            return (mean.float() - target).pow(2).mean()
        log_std = self.log_std.clamp(-5.0, 2.0)
        z = (target - mean.float()) * torch.exp(-log_std)
        return (0.5 * z.pow(2) + log_std).sum(dim=1).mean()
