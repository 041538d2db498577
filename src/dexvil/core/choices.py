"""Every fixed list of choices, written once as a `Literal` (the dataclass fields that take it are annotated
with it, so the CLI's choices come from the same place); `names` gives the tuple and `check` the error."""

from __future__ import annotations

from typing import Any, Literal, get_args

from dexvil.core.errors import ConfigError

TouchMode = Literal["binary", "raw", "off"]
Quality = Literal["fast", "paper"]
Sampler = Literal["windows", "iid"]
Augment = Literal["none", "shift", "color", "shift+color"]
LrSchedule = Literal["constant", "cosine"]
Precision = Literal["auto", "fp32", "bf16"]
Device = Literal["auto", "cpu", "cuda"]
Fusion = Literal["late", "early"]
Loss = Literal["nll", "mse"]
Prediction = Literal["sample", "epsilon"]
GLBackend = Literal["egl", "osmesa", "glfw"]
Compression = Literal["gzip", "lzf", "none"]


def names(choice: Any) -> tuple[str, ...]:
    """The values of a `Literal` choice list, in order."""
    return get_args(choice)


def check(choice: Any, value: object, what: str) -> None:
    """Refuse `value` unless it is one of `choice`'s values: "Unknown <what> 'x': choose one of a, b."."""
    if value not in names(choice):
        raise ConfigError(f"Unknown {what} {value!r}: choose one of {', '.join(names(choice))}.")
