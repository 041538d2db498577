"""DAgger's β schedule: the probability that the expert, not the student, acts at a step of round k."""

from __future__ import annotations

from dataclasses import dataclass

SCHEDULES = ("exponential", "linear")


@dataclass(frozen=True)
class BetaSchedule:
    """β for round k: exponential β0·decay^k (default, the authors'), or linear β0 − decay·k; 0 below `cutoff`."""

    beta0: float = 1.0
    decay: float = 0.2
    kind: str = "exponential"
    cutoff: float = 0.01

    def __post_init__(self) -> None:
        if self.kind not in SCHEDULES:
            raise ValueError(f"Unknown β schedule {self.kind!r}: choose one of {', '.join(SCHEDULES)}.")
        if not 0.0 <= self.beta0 <= 1.0 or self.decay < 0:
            raise ValueError(f"β0 must lie in [0, 1] and the decay be >= 0, got {self.beta0} and {self.decay}.")

    def beta(self, round_index: int) -> float:
        value = self.beta0 * self.decay**round_index if self.kind == "exponential" else self.beta0 - self.decay * round_index
        return 0.0 if value < self.cutoff else min(1.0, value)
