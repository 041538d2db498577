"""The student network of the paper (its Fig. 2): a CNN over camera frames, fused with proprioception and touch.

Late fusion (default) runs one CNN, shared, over each of the K frames and
concatenates their features; early fusion stacks the frames as channels. The
paper flattens the last feature map; the `spatial-softmax` encoder (Levine et
al. 2016, robomimic's default) instead reduces each of N learned keypoint maps
to its expected (x, y) image position, which localises small objects. The
head predicts a Gaussian over normalised actions (mean + a learned log-std);
acting uses the mean. Normalisation statistics live in the module as buffers.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from dexvil.config import ModelConfig
from dexvil.encoders import ENCODERS

_SPATIAL_POOLS = 2  # the keypoint encoder keeps a 1/4-resolution map (the flatten encoder pools to 1/8)
_STD_FLOOR = 1e-3  # dataset std below this (a joint that never moves) is treated as this


def conv_encoder(in_channels: int, channels: tuple[int, ...], pools: int, batch_norm: bool = True) -> nn.Sequential:
    """3×3 conv + batch-norm + ReLU per entry of `channels`, 2×2 max-pooled after the first `pools` of them."""
    layers: list[nn.Module] = []
    for i, out_channels in enumerate(channels):
        norm = nn.BatchNorm2d(out_channels) if batch_norm else nn.Identity()
        layers += [nn.Conv2d(in_channels, out_channels, 3, padding=1), norm, nn.ReLU()]
        if i < pools:
            layers.append(nn.MaxPool2d(2))
        in_channels = out_channels
    return nn.Sequential(*layers)


class SpatialSoftmax(nn.Module):
    """(B, C, H, W) maps → (B, 2N): each of N keypoint maps' softmax-weighted mean (x, y) in [-1, 1]."""

    def __init__(self, in_channels: int, keypoints: int, height: int, width: int) -> None:
        super().__init__()
        self.to_keypoints = nn.Conv2d(in_channels, keypoints, 1)
        self.log_temperature = nn.Parameter(torch.zeros(()))
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, height), torch.linspace(-1, 1, width), indexing="ij")
        self.register_buffer("grid", torch.stack([xs.flatten(), ys.flatten()], dim=1), persistent=False)

    def forward(self, maps: torch.Tensor) -> torch.Tensor:
        logits = self.to_keypoints(maps).flatten(2).float() / self.log_temperature.exp()
        weights = torch.softmax(logits, dim=2)  # (B, N, H·W)
        return (weights @ self.grid).flatten(1)


def flatten_encoder(in_channels: int, image_size: int, channels: tuple[int, ...], batch_norm: bool,
                    options: Any) -> nn.Sequential:
    """The paper's CNN: its last feature map, pooled to 1/8 of the image, is flattened by the policy."""
    return conv_encoder(in_channels, channels, len(channels) - 1, batch_norm)


def spatial_softmax_encoder(in_channels: int, image_size: int, channels: tuple[int, ...], batch_norm: bool,
                            options: Any) -> nn.Sequential:
    """The same convolutions pooled twice, then `options.keypoints` learned (x, y) positions."""
    encoder = conv_encoder(in_channels, channels, _SPATIAL_POOLS, batch_norm)
    side = image_size >> _SPATIAL_POOLS  # 3×3 convolutions keep the size; each 2×2 pool halves it (floored)
    encoder.append(SpatialSoftmax(channels[-1], options.keypoints, side, side))
    return encoder


class VisuomotorPolicy(nn.Module):
    """rgb (B, K, H, W, 3) uint8 + proprio + touch → normalised action mean (B, A)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        frames_in = 1 if config.fusion == "late" else config.frames
        encoder = ENCODERS.get(config.encoder)
        self.encoder = encoder.make(3 * frames_in, config.image_size, config.channels, config.batch_norm,
                                    config.encoder_options)
        with torch.no_grad():
            probe = torch.zeros(1, 3 * frames_in, config.image_size, config.image_size)
            per_pass = self.encoder(probe).flatten(1).shape[1]
        dropout = nn.Dropout(config.dropout) if encoder.dropout else nn.Identity()
        flat = per_pass * (config.frames if config.fusion == "late" else 1)
        self.features = nn.Sequential(nn.Flatten(), dropout, nn.Linear(flat, config.feature_dim), nn.Tanh())
        side = config.proprio_dim * config.use_proprio + config.touch_dim * config.use_touch
        self.head = nn.Sequential(
            nn.Linear(config.feature_dim + side, config.hidden_dim + side), nn.Tanh(),
            nn.Linear(config.hidden_dim + side, config.action_dim),
        )
        # Learned by the NLL only (MSE leaves it out, so nothing, DDP included, expects a gradient for it).
        self.log_std = nn.Parameter(torch.zeros(config.action_dim), requires_grad=config.loss == "nll")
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

    def forward(self, rgb: torch.Tensor, proprio: torch.Tensor | None = None, touch: torch.Tensor | None = None,
                stacks: torch.Tensor | None = None) -> torch.Tensor:
        """Normalised action means of B stacks: `rgb` (B, K, H, W, 3), or distinct frames (N, H, W, 3)
        with `stacks` (B, K) long rows into them.

        Late fusion encodes each of the N distinct frames once and assembles the
        stacks from their features; in eval mode that equals `forward(rgb[stacks])`.
        """
        if stacks is None:
            return self.head(self.fuse(rgb, proprio, touch))
        if self.config.fusion == "early":
            return self(rgb[stacks], proprio, touch)
        encoded = self.encode_frames(rgb)[stacks].reshape(len(stacks), -1)
        return self.head(self.fuse_encoded(encoded, proprio, touch))

    def encode_frames(self, frames: torch.Tensor) -> torch.Tensor:
        """Late fusion's per-frame CNN: (N, H, W, 3) uint8 → (N, D) features of each frame alone."""
        if self.config.fusion != "late":
            raise ValueError("Frames are encoded one by one only with late fusion.")
        return self.encoder(self.to_images(frames)).reshape(len(frames), -1)

    def fuse(self, rgb: torch.Tensor, proprio: torch.Tensor | None = None,
             touch: torch.Tensor | None = None) -> torch.Tensor:
        """The head's input: image features, normalised proprio and touch, concatenated."""
        batch, frames, height, width, _ = rgb.shape
        if self.config.fusion == "late":
            encoded = self.encode_frames(rgb.reshape(batch * frames, height, width, 3))
        else:  # the K frames as 3K channels of one image
            stacked = rgb.permute(0, 2, 3, 1, 4).reshape(batch, height, width, frames * 3)
            encoded = self.encoder(self.to_images(stacked))
        return self.fuse_encoded(encoded.reshape(batch, -1), proprio, touch)

    @staticmethod
    def to_images(pixels: torch.Tensor) -> torch.Tensor:
        """(N, H, W, C) uint8 → (N, C, H, W) float in [0, 1], channels_last (the permuted layout: no copy).

        channels_last is the faster layout on CPU for training and for acting alike (bench_train.py).
        """
        return pixels.permute(0, 3, 1, 2).float().div_(255.0).contiguous(memory_format=torch.channels_last)

    def fuse_encoded(self, encoded: torch.Tensor, proprio: torch.Tensor | None = None,
                     touch: torch.Tensor | None = None) -> torch.Tensor:
        """The head's input from the CNN's output of a stack (B, ·), proprio and touch."""
        parts = [self.features(encoded)]
        if self.config.use_proprio:
            parts.append((proprio - self.proprio_mean) / self.proprio_std)
        if self.config.use_touch:
            parts.append(touch)
        return torch.cat(parts, dim=1).to(parts[0].dtype)

    @property
    def fused_dim(self) -> int:
        return self.head[0].in_features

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
