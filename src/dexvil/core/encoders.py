"""The image encoders a `VisuomotorPolicy` can use per frame, by name, each with its own options.

An encoder maps images (N, C, H, W) in [0, 1] to features (N, ...) that the policy flattens. Built-ins:
`flatten` (the paper's CNN; its last feature map flattened, with dropout before the feature layer) and
`spatial-softmax` (the same convolutions pooled twice, then `keypoints` learned (x, y) positions).
A new encoder is a builder plus one `register_encoder` line; its options dataclass gives its CLI flags.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

from dexvil.core.registry import Registry, check_options, resolve


@dataclass(frozen=True)
class NoOptions:
    """An encoder without options."""


@dataclass(frozen=True)
class SpatialSoftmaxOptions:
    keypoints: int = 32
    """spatial-softmax: learned keypoints per frame, each an expected (x, y) image position."""


@dataclass(frozen=True)
class Encoder:
    """A registered encoder."""

    name: str
    build: str | Callable[..., Any]
    """build(in_channels, image_size, channels, batch_norm, options) -> torch module (or "module:function")."""
    options: type = NoOptions
    dropout: bool = True
    """Whether the policy's dropout applies to its output (not to keypoint coordinates)."""
    summary: str = ""

    def make(self, in_channels: int, image_size: int, channels: tuple[int, ...], batch_norm: bool,
             options: Mapping[str, Any]) -> Any:
        return resolve(self.build)(in_channels, image_size, channels, batch_norm, self.parse(options))

    def parse(self, options: Mapping[str, Any]) -> Any:
        """The options dataclass from a dict, with one sentence for a key it does not have."""
        check_options(self.options, options, f"{self.name} encoder")
        return self.options(**options)


ENCODERS: Registry[Encoder] = Registry("encoder")


def register_encoder(name: str, build: str | Callable[..., Any], options: type = NoOptions, *,
                     dropout: bool = True, summary: str = "") -> Encoder:
    """Make `name` usable as `ModelConfig(encoder=name)` and `dexvil train … --encoder name`."""
    return ENCODERS.register(name, Encoder(name, build, options, dropout, summary))


def default_options(name: str) -> dict[str, Any]:
    """The encoder's options at their defaults, as stored in a model config."""
    return asdict(ENCODERS.get(name).options())


register_encoder("flatten", "dexvil.networks.models:flatten_encoder", summary="the paper's CNN (default)")
register_encoder("spatial-softmax", "dexvil.networks.models:spatial_softmax_encoder", SpatialSoftmaxOptions, dropout=False,
                 summary="learned keypoints' (x, y) per frame")
