"""Intervals that match how dexvil evaluates: every seed of a cell scored on the same episodes.

One method per kind of cell (docs/protocol.md):

- one seed: the Wilson score interval of its successes (`wilson_interval`);
- several seeds: a bootstrap that resamples the seeds and the shared episodes jointly (`joint_bootstrap`): each
  draw picks seeds with replacement and one set of episode indices with replacement, applied to every seed, so
  an easy draw of episodes is easy for every seed at once, as it is in the data;
- "A beats B": the paired difference on the same episodes (`paired_difference`), A's and B's seeds resampled
  apart (they are different runs), the episodes jointly; where every draw would give the same difference (every
  seed succeeding on every episode, say), Newcombe's score interval for paired proportions (`newcombe_paired`).

Written here rather than taken from `rliable`: its stratified bootstrap resamples runs (seeds) and treats each
run's score as exact, so the shared test episodes, the larger source of spread at 3 seeds, are not resampled.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

Z95 = 1.959964
DRAWS = 10_000


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """95% Wilson score interval for a binomial proportion (sound at 0% and 100%)."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    # at 0 and all successes the ends are exactly 0 and 1: the subtraction leaves rounding (4e-19 at 0 of 500)
    return (0.0 if successes == 0 else max(0.0, centre - half), 1.0 if successes == trials else min(1.0, centre + half))


def episode_matrix(per_seed: Sequence[Sequence[dict]]) -> np.ndarray:
    """Seeds × episodes of 0/1 successes from each seed's per-episode records ({"seed", "success"}), which must
    cover the same episodes (the columns follow the first seed's order)."""
    if not per_seed:
        raise ValueError("Need at least one seed's episodes.")
    order = [episode["seed"] for episode in per_seed[0]]
    rows = []
    for episodes in per_seed:
        by_seed = {episode["seed"]: float(episode["success"]) for episode in episodes}
        if sorted(by_seed) != sorted(order):
            raise ValueError("The seeds of a cell were scored on different episodes: evaluate them on the same ones.")
        rows.append([by_seed[seed] for seed in order])
    return np.asarray(rows, float)


def joint_bootstrap(matrix: np.ndarray, *, draws: int = DRAWS, seed: int = 0) -> tuple[float, float]:
    """95% percentile interval of the mean success of a seeds × episodes matrix, resampling seeds and the shared
    episode indices jointly."""
    matrix = np.asarray(matrix, float)
    rng = np.random.default_rng(seed)
    means = _resampled_means(matrix, rng, draws, rng.integers(matrix.shape[1], size=(draws, matrix.shape[1])))
    low, high = np.percentile(means, [2.5, 97.5])
    return float(low), float(high)


def cell_interval(matrix: np.ndarray) -> tuple[float, float]:
    """A cell's 95% interval: Wilson for one seed, the joint bootstrap for several. A cell whose episodes are all
    alike (every one a success, or every one a failure), where no bootstrap can leave the point, gets the Wilson
    interval of one seed's episodes: the shared episodes are the sample, however many seeds saw them."""
    matrix = np.asarray(matrix, float)
    if matrix.shape[0] == 1 or matrix.min() == matrix.max():
        return wilson_interval(round(matrix.mean() * matrix.shape[1]), matrix.shape[1])
    return joint_bootstrap(matrix)


def cell_method(seeds: int) -> str:
    """The name of `cell_interval`'s method for a cell of `seeds` seeds."""
    return "Wilson" if seeds == 1 else "bootstrap over seeds and shared episodes"


def paired_difference(a: np.ndarray, b: np.ndarray, *, draws: int = DRAWS, seed: int = 0) -> tuple[float, float, float]:
    """Mean of A minus B on the same episodes (the same columns: successes, or drops from clean), with its 95%
    paired bootstrap interval: each draw resamples A's seeds and B's seeds apart and one set of episode indices for
    both; successes that leave every draw the same difference get `newcombe_paired` instead."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape[1] != b.shape[1]:
        raise ValueError("A paired difference needs both cells scored on the same episodes.")
    binary = np.isin(a, (0, 1)).all() and np.isin(b, (0, 1)).all()
    if binary and _one_outcome_per_episode(a) and _one_outcome_per_episode(b) and np.ptp(a[0] - b[0]) == 0:
        return newcombe_paired(a[0], b[0])  # every draw would give the same difference: no bootstrap leaves it
    rng = np.random.default_rng(seed)
    columns = rng.integers(a.shape[1], size=(draws, a.shape[1]))
    differences = _resampled_means(a, rng, draws, columns) - _resampled_means(b, rng, draws, columns)
    low, high = np.percentile(differences, [2.5, 97.5])
    return float(a.mean() - b.mean()), float(low), float(high)


def _one_outcome_per_episode(matrix: np.ndarray) -> bool:
    """Whether every seed of a cell did the same on each episode."""
    return bool((matrix == matrix[0]).all())


def newcombe_paired(a: np.ndarray, b: np.ndarray, z: float = Z95) -> tuple[float, float, float]:
    """A's success minus B's on the same episodes (0/1 each) with Newcombe's score interval for a paired difference
    (his method 10, 1998: the two Wilson intervals joined through the pairs' correlation), which stays open where
    the outcomes leave a bootstrap no spread: every episode alike for both, or every one won by the same side."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    n = a.size
    both, only_a, only_b, neither = (int(np.sum(x & y)) for x, y in ((a, b), (a, ~b), (~a, b), (~a, ~b)))
    p_a, p_b = a.mean(), b.mean()
    (low_a, high_a), (low_b, high_b) = wilson_interval(int(a.sum()), n, z), wilson_interval(int(b.sum()), n, z)
    margins = (both + only_a) * (only_b + neither) * (both + only_b) * (only_a + neither)
    cross = both * neither - only_a * only_b  # Newcombe's correlation, corrected towards 0 by n/2 when positive
    cross = cross - n / 2 if cross > n / 2 else min(cross, 0)
    phi = cross / math.sqrt(margins) if margins else 0.0
    below = math.sqrt(max(0.0, (p_a - low_a) ** 2 - 2 * phi * (p_a - low_a) * (high_b - p_b) + (high_b - p_b) ** 2))
    above = math.sqrt(max(0.0, (high_a - p_a) ** 2 - 2 * phi * (high_a - p_a) * (p_b - low_b) + (p_b - low_b) ** 2))
    difference = float(p_a - p_b)
    return difference, max(-1.0, difference - below), min(1.0, difference + above)


def _resampled_means(matrix: np.ndarray, rng: np.random.Generator, draws: int, columns: np.ndarray) -> np.ndarray:
    """The mean of each draw: seeds resampled with replacement, episode `columns` shared by every seed."""
    per_seed = np.stack([matrix[:, draw].mean(axis=1) for draw in columns])  # draws × seeds
    pick = rng.integers(matrix.shape[0], size=(draws, matrix.shape[0]))
    return np.take_along_axis(per_seed, pick, axis=1).mean(axis=1)


def format_difference(difference: tuple[float, float, float]) -> str:
    """A paired difference with its interval, as every table and claim prints it: "+0.077 (+0.044 to +0.112)"."""
    mean, low, high = difference
    return f"{mean:+.3f} ({low:+.3f} to {high:+.3f})"


def wording(difference: tuple[float, float, float], better: str, worse: str) -> str:
    """A claim worded from its paired interval: "A above B" only if the interval excludes 0."""
    _, low, high = difference
    numbers = format_difference(difference)
    if low > 0:
        return f"{better} above {worse}: {numbers}"
    if high < 0:
        return f"{better} below {worse}: {numbers}"
    return f"{better} − {worse}: {numbers}, no difference these episodes resolve"
