"""Which torch device a run trains on."""

from __future__ import annotations

import torch

from dexvil.core.errors import ConfigError


def resolve_device(device: str) -> torch.device:
    """auto: CUDA when PyTorch sees a GPU, else the CPU; cuda without one is refused in one sentence."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device == "cuda" and not torch.cuda.is_available():
        raise ConfigError("--device cuda was asked for, but PyTorch sees no CUDA GPU here: use --device cpu or auto.")
    return torch.device(device)
