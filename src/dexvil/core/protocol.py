"""The evaluation protocol: three disjoint seed ranges, and what may read each.

- **train**: collection and training (demonstrations, DAgger's rollouts, PPO's environments, initialisation).
- **validation**: every choice (budgets, epochs, rounds, learning rates, variants, stopping points, checkpoint
  picks) and every per-round curve. It holds 100000-100099, the set cpu-long's first sweep called "final" and
  its budget studies read: read by choices, so validation.
- **test**: the final score of a final student, taken once (`TEST_EPISODES` episodes from `TEST.first`); no
  choice reads it. `tests/test_protocol.py` checks every committed result against this.

An episode's seed fixes its initial state and goal, so a range is a set of episodes. Light to import.
"""

from __future__ import annotations

from dataclasses import dataclass

from dexvil.core.errors import ConfigError


@dataclass(frozen=True)
class SeedRange:
    """Seeds first … stop − 1, for one use."""

    name: str
    first: int
    stop: int
    use: str

    def __contains__(self, seed: object) -> bool:
        return isinstance(seed, int) and self.first <= seed < self.stop

    def holds(self, first: int, count: int) -> bool:
        """Whether seeds first … first + count − 1 all lie in this range."""
        return count <= 0 or (first in self and first + count - 1 in self)

    def check(self, first: int, count: int, what: str) -> None:
        """Refuse seeds first … first + count − 1 for `what` unless they all lie in this range."""
        if not self.holds(first, count):
            raise ConfigError(f"{what} would read seeds {first}-{first + count - 1}, outside the {self.name} range "
                              f"{self.first}-{self.stop - 1} ({self.use}): pick seeds in that range "
                              "(dexvil.core.protocol; docs/protocol.md).")

    def as_dict(self) -> dict[str, object]:
        return {"first": self.first, "last": self.stop - 1, "use": self.use}


TRAIN = SeedRange("train", 0, 10_000, "collection and training")
VALIDATION = SeedRange("validation", 10_000, 2_000_000, "every choice and per-round curve")
TEST = SeedRange("test", 2_000_000, 3_000_000, "the final score of a final student, once")
SPLITS = (TRAIN, VALIDATION, TEST)
TEST_EPISODES = 500
"""Test episodes per final student: a Wilson half-width of at most 0.045."""
VALIDATION_FINAL_SEED = 100_000
"""First seed of the validation set a final student is also scored on (100 episodes), the set cpu-long's first
sweep scored its final students on: the same student on both sets shows what the choice of episodes does."""


def split_of(first: int, count: int) -> str:
    """The name of the range that holds seeds first … first + count − 1 ("none" if no one range does)."""
    return next((split.name for split in SPLITS if split.holds(first, count)), "none")


def seed_ranges() -> dict[str, dict[str, object]]:
    """The three ranges, as a result file records them."""
    return {split.name: split.as_dict() for split in SPLITS}
