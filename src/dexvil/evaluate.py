"""Success-rate summaries of rollouts, by each task's own success rule."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from dexvil.rollout import EpisodeResult


@dataclass(frozen=True)
class EvalSummary:
    episodes: int
    success_rate: float
    success_ci95: tuple[float, float]
    """Wilson score interval of the success rate."""
    mean_return: float
    seconds_per_episode: float

    def as_dict(self) -> dict:
        return asdict(self)


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval for a binomial proportion (sound at 0% and 100%)."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarize(results: Sequence[EpisodeResult]) -> EvalSummary:
    if not results:
        raise ValueError("No episodes to summarise.")
    successes = sum(r.success for r in results)
    return EvalSummary(
        episodes=len(results),
        success_rate=successes / len(results),
        success_ci95=wilson_interval(successes, len(results)),
        mean_return=float(np.mean([r.episode_return for r in results])),
        seconds_per_episode=float(np.mean([r.seconds for r in results])),
    )
