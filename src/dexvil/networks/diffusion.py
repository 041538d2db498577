"""Diffusion policy (Chi et al., RSS 2023): a chunk of actions denoised by a 1-D temporal U-Net, conditioned
(FiLM) on the shared observation encoder's fused frame, proprio and touch features.

Training is DDPM over `train_timesteps` noise levels of the squared-cosine schedule, the U-Net predicting the
clean chunk (`prediction="sample"`, as 3D Diffusion Policy trains) or its noise (`"epsilon"`, Chi et al.'s);
acting runs `inference_steps` deterministic DDIM steps from Gaussian noise, clipping each predicted clean
chunk to the env's action box. Actions are learned in that box as the env executes them (`BoxActions`),
which is what Chi et al.'s min-max normalisation maps them to.

The schedule and the DDIM step are written here, not taken from `diffusers`: they are a few lines, and
importing diffusers costs every rollout worker seconds and pulls in the Hugging Face hub client;
`tests/test_networks.py` checks both against diffusers' `DDPMScheduler` and `DDIMScheduler`.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from dexvil.networks.configs import DiffusionConfig
from dexvil.networks.models import ACTION_BOX, BoxActions, FrameStudent

_STEP_EMBEDDING = 128  # Chi et al.'s diffusion-step embedding width
_GROUPS = 8


def squared_cosine_betas(steps: int, max_beta: float = 0.999) -> torch.Tensor:
    """The noise added at each of `steps` levels: Nichol & Dhariwal's cosine schedule (diffusers'
    "squaredcos_cap_v2"), each β capped at `max_beta`."""
    def alpha_bar(t: float) -> float:
        return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2

    return torch.tensor([min(1 - alpha_bar((i + 1) / steps) / alpha_bar(i / steps), max_beta)
                         for i in range(steps)], dtype=torch.float64)


def ddim_timesteps(train_steps: int, inference_steps: int) -> list[int]:
    """The noise levels DDIM visits, highest first, evenly spaced from 0 (diffusers' "leading" spacing)."""
    ratio = train_steps // inference_steps
    return [i * ratio for i in reversed(range(inference_steps))]


def ddim_step(output: torch.Tensor, t: int, previous: int, sample: torch.Tensor, alphas_cumprod: torch.Tensor,
              clip: float, prediction: str) -> torch.Tensor:
    """The deterministic DDIM update (η = 0) from level `t` to `previous` (−1: the clean sample), from the
    network's `output` (its noise or its clean sample, as `prediction` says), the predicted clean sample clipped
    to ±`clip` (diffusers' DDIMScheduler with set_alpha_to_one)."""
    alpha = alphas_cumprod[t]
    alpha_previous = alphas_cumprod[previous] if previous >= 0 else alphas_cumprod.new_ones(())
    if prediction == "epsilon":
        noise, clean = output, (sample - (1 - alpha).sqrt() * output) / alpha.sqrt()
    else:
        noise, clean = (sample - alpha.sqrt() * output) / (1 - alpha).sqrt(), output
    return alpha_previous.sqrt() * clean.clamp(-clip, clip) + (1 - alpha_previous).sqrt() * noise


class _StepEmbedding(nn.Module):
    """Diffusion level t (B,) → sinusoidal features, then an MLP (B, width)."""

    def __init__(self, width: int) -> None:
        super().__init__()
        self.width = width
        self.mlp = nn.Sequential(nn.Linear(width, 4 * width), nn.Mish(), nn.Linear(4 * width, width))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.width // 2
        frequencies = torch.exp(-math.log(10000) * torch.arange(half, device=t.device) / (half - 1))
        angles = t.float()[:, None] * frequencies[None]
        return self.mlp(torch.cat([angles.sin(), angles.cos()], dim=1))


def _conv_block(channels_in: int, channels_out: int, kernel_size: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv1d(channels_in, channels_out, kernel_size, padding=kernel_size // 2),
                         nn.GroupNorm(_GROUPS, channels_out), nn.Mish())


class _ResidualBlock(nn.Module):
    """Two conv blocks, the first's output scaled and shifted by the condition (FiLM), plus a skip."""

    def __init__(self, channels_in: int, channels_out: int, condition: int, kernel_size: int) -> None:
        super().__init__()
        self.first = _conv_block(channels_in, channels_out, kernel_size)
        self.second = _conv_block(channels_out, channels_out, kernel_size)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(condition, 2 * channels_out))
        self.skip = nn.Conv1d(channels_in, channels_out, 1) if channels_in != channels_out else nn.Identity()

    def forward(self, x: torch.Tensor, condition: torch.Tensor) -> torch.Tensor:
        scale, shift = self.film(condition)[:, :, None].chunk(2, dim=1)
        return self.second(scale * self.first(x) + shift) + self.skip(x)


class TemporalUnet(nn.Module):
    """Chi et al.'s conditional 1-D U-Net: noisy chunks (B, A, H), levels t (B,), condition (B, C) → the noise.

    Each level has two FiLM residual blocks, then halves the horizon (all but the last); the way up mirrors
    it with skip connections.
    """

    def __init__(self, action_dim: int, condition_dim: int, down_dims: tuple[int, ...], kernel_size: int) -> None:
        super().__init__()
        self.step = _StepEmbedding(_STEP_EMBEDDING)
        condition = _STEP_EMBEDDING + condition_dim
        levels = list(zip((action_dim, *down_dims[:-1]), down_dims))

        def block(channels_in: int, channels_out: int) -> _ResidualBlock:
            return _ResidualBlock(channels_in, channels_out, condition, kernel_size)

        halve = [nn.Conv1d(b, b, 3, 2, 1) for _, b in levels[:-1]] + [nn.Identity()]
        self.down = nn.ModuleList(nn.ModuleList([block(a, b), block(b, b), down])
                                  for (a, b), down in zip(levels, halve))
        self.middle = nn.ModuleList([block(down_dims[-1], down_dims[-1]) for _ in range(2)])
        self.up = nn.ModuleList(nn.ModuleList([block(2 * b, a), block(a, a), nn.ConvTranspose1d(a, a, 4, 2, 1)])
                                for a, b in reversed(levels[1:]))
        self.out = nn.Sequential(_conv_block(down_dims[0], down_dims[0], kernel_size),
                                 nn.Conv1d(down_dims[0], action_dim, 1))

    def forward(self, x: torch.Tensor, t: torch.Tensor, condition: torch.Tensor) -> torch.Tensor:
        condition = torch.cat([self.step(t), condition], dim=1)
        skips = []
        for first, second, down in self.down:
            x = second(first(x, condition), condition)
            skips.append(x)
            x = down(x)
        for block in self.middle:
            x = block(x, condition)
        for first, second, up in self.up:
            x = up(second(first(torch.cat([x, skips.pop()], dim=1), condition), condition))
        return self.out(x)


class DiffusionPolicy(BoxActions, FrameStudent):
    """The shared observation encoder, then a `TemporalUnet` that denoises chunks of `horizon` actions."""

    def __init__(self, config: DiffusionConfig) -> None:
        super().__init__(config)
        self.unet = TemporalUnet(config.action_dim, self.fused_dim, config.down_dims, config.kernel_size)
        alphas = 1 - squared_cosine_betas(config.train_timesteps)
        self.register_buffer("alphas_cumprod", torch.cumprod(alphas, 0).float(), persistent=False)
        self.generator = torch.Generator()
        """Acting's noise (reset by `StudentPolicy` with every episode)."""

    def training_loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """DDPM's MSE of the predicted noise (or clean chunk: `prediction`) at a random level per sample (fixed
        noise in eval mode, so that a validation loss compares across epochs)."""
        target = self.normalise_action(self.action_chunks(batch)).float()
        condition = self.fuse_encoded(self.encode(batch["frames"], batch["stacks"]), batch["proprio"],
                                      batch.get("touch"))
        generator = None if self.training else torch.Generator().manual_seed(0)
        noise = torch.randn(target.shape, generator=generator).to(target.device)
        t = torch.randint(0, self.config.train_timesteps, (len(target),), generator=generator).to(target.device)
        alpha = self.alphas_cumprod[t][:, None, None]
        noisy = alpha.sqrt() * target + (1 - alpha).sqrt() * noise
        predicted = self.unet(noisy.transpose(1, 2), t, condition).transpose(1, 2)
        return (predicted.float() - (noise if self.config.prediction == "epsilon" else target)).pow(2).mean()

    def actions(self, encoded: torch.Tensor, proprio: torch.Tensor | None,
                touch: torch.Tensor | None) -> torch.Tensor:
        """DDIM from Gaussian noise (drawn from `self.generator`) to a chunk in the action box."""
        condition = self.fuse_encoded(encoded, proprio, touch)
        shape = (len(condition), self.config.action_dim, self.config.horizon)
        sample = torch.randn(shape, generator=self.generator).to(condition.device)
        levels = ddim_timesteps(self.config.train_timesteps, self.config.inference_steps)
        for t, previous in zip(levels, [*levels[1:], -1]):
            steps = torch.full((len(condition),), t, device=condition.device)
            output = self.unet(sample, steps, condition).float()
            sample = ddim_step(output, t, previous, sample, self.alphas_cumprod, ACTION_BOX, self.config.prediction)
        return sample.transpose(1, 2)
