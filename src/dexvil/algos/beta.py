"""DAgger's β schedule: the probability that the expert, not the student, acts at a step of round k."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from dexvil.core.errors import ConfigError

SCHEDULES = ("exponential", "linear")


@dataclass(frozen=True)
class BetaSchedule:
    """β for round k: exponential β0·decay^k (default, the authors'), or linear β0 − decay·k; 0 below `cutoff`."""

    beta0: float = 1.0
    """β of round 0: P(expert acts) per step"""
    decay: float = field(default=0.2, metadata={"flag": "beta-decay"})
    """exponential: β ← decay·β each round; linear: β ← β − decay"""
    kind: Literal["exponential", "linear"] = field(default="exponential", metadata={"flag": "beta-schedule"})
    """exponential: β0·decay^k (the authors'); linear: β0 − decay·k"""
    cutoff: float = field(default=0.01, metadata={"flag": "beta-cutoff"})
    """β below this is 0 (the student alone acts)"""

    def __post_init__(self) -> None:
        if self.kind not in SCHEDULES:
            raise ConfigError(f"Unknown β schedule {self.kind!r}: choose one of {', '.join(SCHEDULES)}.")
        if not 0.0 <= self.beta0 <= 1.0 or self.decay < 0:
            raise ConfigError(f"β0 must lie in [0, 1] and the decay be >= 0, got {self.beta0} and {self.decay}.")

    def beta(self, round_index: int) -> float:
        value = self.beta0 * self.decay**round_index if self.kind == "exponential" else self.beta0 - self.decay * round_index
        return 0.0 if value < self.cutoff else min(1.0, value)
