"""Image augmentation of a training batch, per sample, every frame of a sample's stack alike.

`shift` is DrQ's (Kostrikov et al. 2020): each sample's frames moved by its own random (dy, dx) in ±4 px,
edges replicated (the same as replicate-padding by 4 and cropping back at a random offset). `color` jitters
each sample's brightness, contrast and saturation by up to ±30 % (RAD's colour jitter without its hue
rotation). A batch from `DemoDataset.frame_batch` shares frames between the stacks of neighbouring samples;
augmenting gives each sample its own copy of its frames first, so the encode-once saving is given up for
augmented batches (a shift drawn per shared frame would move a sample's frames apart, and one drawn per
episode gave a batch of 128 only its ≤ 8 episodes' shifts, which is what earlier versions did).
"""

from __future__ import annotations

import torch

from dexvil.core.choices import Augment

SHIFT_PIXELS = 4
JITTER = 0.3


def augment_batch(batch: dict[str, torch.Tensor], augment: Augment, generator: torch.Generator) -> dict:
    """`batch` with each sample's frames augmented its own way (`augment`: none, shift, color, shift+color)."""
    if augment == "none":
        return batch
    stacks = batch["stacks"]
    samples, frames_per_sample = stacks.shape
    frames = batch["frames"][stacks.reshape(-1)]  # each sample's own copy of its frames
    owner = torch.arange(samples, device=frames.device).repeat_interleave(frames_per_sample)
    if "shift" in augment:
        frames = random_shift(frames, owner, SHIFT_PIXELS, generator)
    if "color" in augment:
        frames = color_jitter(frames, owner, JITTER, generator)
    return {**batch, "frames": frames, "stacks": torch.arange(len(frames), device=frames.device).reshape(stacks.shape)}


def random_shift(frames: torch.Tensor, groups: torch.Tensor, pad: int, generator: torch.Generator) -> torch.Tensor:
    """Shift frames (N, H, W, 3) by a random (dy, dx) in [-pad, pad] per group (N,), replicating edges."""
    _, height, width, _ = frames.shape
    labels, group = torch.unique(groups, return_inverse=True)
    dy = torch.randint(-pad, pad + 1, (len(labels),), generator=generator).to(frames.device)[group]
    dx = torch.randint(-pad, pad + 1, (len(labels),), generator=generator).to(frames.device)[group]
    rows = (torch.arange(height, device=frames.device)[None] + dy[:, None]).clamp(0, height - 1)
    cols = (torch.arange(width, device=frames.device)[None] + dx[:, None]).clamp(0, width - 1)
    index = torch.arange(len(frames), device=frames.device)[:, None, None]
    return frames[index, rows[:, :, None], cols[:, None, :]]


def color_jitter(frames: torch.Tensor, groups: torch.Tensor, strength: float,
                 generator: torch.Generator) -> torch.Tensor:
    """Scale brightness, contrast (about each frame's mean grey) and saturation (about each pixel's grey) of
    uint8 frames (N, H, W, 3) by factors drawn from [1 − strength, 1 + strength] per group (N,)."""
    labels, group = torch.unique(groups, return_inverse=True)
    factors = 1 + strength * (2 * torch.rand(3, len(labels), generator=generator) - 1)
    brightness, contrast, saturation = (f.to(frames.device)[group][:, None, None, None] for f in factors)
    weights = torch.tensor([0.299, 0.587, 0.114], device=frames.device)  # ITU-R 601 luma
    images = frames.float() * brightness
    grey = (images * weights).sum(dim=3, keepdim=True)
    images = (images - grey.mean(dim=(1, 2), keepdim=True)) * contrast + grey.mean(dim=(1, 2), keepdim=True)
    grey = (images * weights).sum(dim=3, keepdim=True)
    images = (images - grey) * saturation + grey
    return images.clamp(0, 255).round().to(torch.uint8)
