"""The student network of the paper (its Fig. 2): a CNN over camera frames, fused with proprioception and touch.

Late fusion (default) runs one CNN, shared, over each of the K frames and
concatenates their features; early fusion stacks the frames as channels. The
paper flattens the last feature map; the `spatial-softmax` encoder (Levine et
al. 2016, robomimic's default) instead reduces each of N learned keypoint maps
to its expected (x, y) image position, which localises small objects. The
head predicts a Gaussian over normalised actions (mean + a learned log-std);
acting uses the mean. Normalisation statistics live in the module as buffers. `FrameStudent` is the part
every policy class shares (`dexvil.networks` holds the others).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from dexvil.core.config import ModelConfig, ObservationConfig
from dexvil.core.encoders import ENCODERS

_SPATIAL_POOLS = 2  # the keypoint encoder keeps a 1/4-resolution map (the flatten encoder pools to 1/8)
ACTION_BOX = 1.0
"""gymnasium-robotics' Adroit envs execute clip(action, -1, 1)."""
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


class FrameStudent(nn.Module):
    """What every policy class shares: the per-frame encoder over a stack of K frames, the fused features,
    and the proprio and action normalisation (buffers, set from dataset statistics).

    A policy class subclasses it and adds `actions` (what it does when acting) and `training_loss` (what
    the one training loop minimises); `horizon` is the length of the action chunks it predicts (1: one action).
    `fused=False` leaves out the feature layer (a class that reads the per-frame tokens instead).
    """

    def __init__(self, config: ObservationConfig, *, fused: bool = True) -> None:
        super().__init__()
        self.config = config
        self.tokens = config.frames if config.fusion == "late" else 1
        channels_in = 3 * config.frames // self.tokens  # one frame's 3 channels, or the stack's 3K
        encoder = ENCODERS.get(config.encoder)
        self.encoder = encoder.make(channels_in, config.image_size, config.channels, config.batch_norm,
                                    config.encoder_options)
        with torch.no_grad():
            probe = torch.zeros(1, channels_in, config.image_size, config.image_size)
            self.token_dim = self.encoder(probe).flatten(1).shape[1]
        if fused:
            dropout = nn.Dropout(config.dropout) if encoder.dropout else nn.Identity()
            self.features = nn.Sequential(nn.Flatten(), dropout, nn.Linear(self.tokens * self.token_dim,
                                                                           config.feature_dim), nn.Tanh())
        for name, size in (("proprio", config.proprio_dim), ("action", config.action_dim)):
            self.register_buffer(f"{name}_mean", torch.zeros(size))
            self.register_buffer(f"{name}_std", torch.ones(size))
        self.register_buffer("proprio_fed", torch.as_tensor(config.proprio_fed), persistent=False)

    @property
    def horizon(self) -> int:
        """Actions per prediction."""
        return getattr(self.config, "horizon", 1)

    def set_stats(self, stats: dict) -> None:
        """Normalisation from dataset statistics (proprio_mean, proprio_std, action_mean, action_std)."""
        for name in ("proprio_mean", "proprio_std", "action_mean", "action_std"):
            value = torch.as_tensor(stats[name], dtype=torch.float32)
            if name.endswith("_std"):
                value = value.clamp_min(_STD_FLOOR)
            getattr(self, name).copy_(value)

    def encode(self, rgb: torch.Tensor, stacks: torch.Tensor | None = None) -> torch.Tensor:
        """Tokens (B, T, D) of B frame stacks: `rgb` (B, K, H, W, 3) uint8, or distinct frames (N, H, W, 3)
        with `stacks` (B, K) long rows into them. Late fusion: T = K tokens, one per frame, each distinct
        frame encoded once; early fusion: one token of the K frames stacked as channels."""
        late = self.config.fusion == "late"
        if stacks is not None:
            return self.encode_frames(rgb)[stacks] if late else self.encode(rgb[stacks])
        batch, frames, height, width, _ = rgb.shape
        if late:
            return self.encode_frames(rgb.reshape(batch * frames, height, width, 3)).reshape(batch, frames, -1)
        stacked = rgb.permute(0, 2, 3, 1, 4).reshape(batch, height, width, frames * 3)
        return self.encoder(self.to_images(stacked)).reshape(batch, 1, -1)

    def encode_frames(self, frames: torch.Tensor) -> torch.Tensor:
        """Late fusion's per-frame CNN: (N, H, W, 3) uint8 → (N, D) features of each frame alone."""
        if self.config.fusion != "late":
            raise ValueError("Frames are encoded one by one only with late fusion.")
        return self.encoder(self.to_images(frames)).reshape(len(frames), -1)

    @staticmethod
    def to_images(pixels: torch.Tensor) -> torch.Tensor:
        """(N, H, W, C) uint8 → (N, C, H, W) float in [0, 1], channels_last (the permuted layout: no copy).

        channels_last is the faster layout on CPU for training and for acting alike (bench_train.py).
        """
        return pixels.permute(0, 3, 1, 2).float().div_(255.0).contiguous(memory_format=torch.channels_last)

    def fuse(self, rgb: torch.Tensor, proprio: torch.Tensor | None = None,
             touch: torch.Tensor | None = None) -> torch.Tensor:
        """The fused features of frame stacks `rgb` (B, K, H, W, 3), proprio and touch."""
        return self.fuse_encoded(self.encode(rgb), proprio, touch)

    def fuse_encoded(self, encoded: torch.Tensor, proprio: torch.Tensor | None = None,
                     touch: torch.Tensor | None = None) -> torch.Tensor:
        """Image features of encoded stacks (B, T, D), normalised proprio and touch, concatenated."""
        parts = [self.features(encoded), *self.side_inputs(proprio, touch)]
        return torch.cat(parts, dim=1).to(parts[0].dtype)

    def side_inputs(self, proprio: torch.Tensor | None, touch: torch.Tensor | None) -> list[torch.Tensor]:
        """The normalised proprio and the touch the config feeds, in that order."""
        parts = []
        if self.config.use_proprio:
            parts.append(((proprio - self.proprio_mean) / self.proprio_std)[:, self.proprio_fed])
        if self.config.use_touch:
            parts.append(touch)
        return parts

    @property
    def fused_dim(self) -> int:
        return self.config.feature_dim + sum(self.config.side_dims)

    def normalise_action(self, action: torch.Tensor) -> torch.Tensor:
        return (action - self.action_mean) / self.action_std

    def unnormalise_action(self, normalised: torch.Tensor) -> torch.Tensor:
        return normalised * self.action_std + self.action_mean

    def actions(self, encoded: torch.Tensor, proprio: torch.Tensor | None,
                touch: torch.Tensor | None) -> torch.Tensor:
        """Acting: the actions (B, horizon, A), in the env's units, of encoded stacks (B, T, D)."""
        raise NotImplementedError

    def training_loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The loss the training loop minimises on a `DemoDataset.frame_batch(…, horizon=self.horizon)`."""
        raise NotImplementedError

    @staticmethod
    def action_chunks(batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """A batch's target chunks (B, horizon, A) (horizon 1: its actions)."""
        return batch["actions"] if "actions" in batch else batch["action"][:, None]


class BoxActions:
    """For a policy class that learns actions in the env's action box, as the env executes them (targets
    clipped to ±`ACTION_BOX`, no dataset statistics): mixed in before `FrameStudent`."""

    def normalise_action(self, action: torch.Tensor) -> torch.Tensor:
        return action.clamp(-ACTION_BOX, ACTION_BOX)

    def unnormalise_action(self, normalised: torch.Tensor) -> torch.Tensor:
        return normalised


class VisuomotorPolicy(FrameStudent):
    """The paper's network: rgb (B, K, H, W, 3) uint8 + proprio + touch → normalised action mean (B, A)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        side = sum(config.side_dims)  # the proprio and touch the head is fed
        self.head = nn.Sequential(
            nn.Linear(config.feature_dim + side, config.hidden_dim + side), nn.Tanh(),
            nn.Linear(config.hidden_dim + side, config.action_dim),
        )
        # Learned by the NLL only (MSE leaves it out, so nothing, DDP included, expects a gradient for it).
        self.log_std = nn.Parameter(torch.zeros(config.action_dim), requires_grad=config.loss == "nll")

    def forward(self, rgb: torch.Tensor, proprio: torch.Tensor | None = None, touch: torch.Tensor | None = None,
                stacks: torch.Tensor | None = None) -> torch.Tensor:
        """Normalised action means of B stacks: `rgb` (B, K, H, W, 3), or distinct frames (N, H, W, 3)
        with `stacks` (B, K) long rows into them (in eval mode that equals `forward(rgb[stacks])`)."""
        return self.head(self.fuse_encoded(self.encode(rgb, stacks), proprio, touch))

    def actions(self, encoded: torch.Tensor, proprio: torch.Tensor | None,
                touch: torch.Tensor | None) -> torch.Tensor:
        mean = self.head(self.fuse_encoded(encoded, proprio, touch))
        return self.unnormalise_action(mean.float())[:, None]

    def training_loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        mean = self(batch["frames"], batch["proprio"], batch.get("touch"), stacks=batch["stacks"])
        return self.loss(mean, batch["action"])

    def loss(self, mean: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Gaussian negative log-likelihood with the learned log-std (the authors'), or MSE; per sample, averaged."""
        target = self.normalise_action(action)
        if self.config.loss == "mse":
            return (mean.float() - target).pow(2).mean()
        log_std = self.log_std.clamp(-5.0, 2.0)
        z = (target - mean.float()) * torch.exp(-log_std)
        return (0.5 * z.pow(2) + log_std).sum(dim=1).mean()
