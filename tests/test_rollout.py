"""Parallel rollouts give the same episodes as a single process."""

import pytest

from dexvil.experts import load_expert
from dexvil.rollout import EnvConfig, run_episodes


def test_workers_do_not_change_results():
    config = EnvConfig(task="door", size=32)
    expert = load_expert("door")
    serial = run_episodes(config, expert, [4, 2, 9], workers=1, progress=False)
    parallel = run_episodes(config, expert, [4, 2, 9], workers=2, progress=False)
    assert [r.seed for r in parallel] == [4, 2, 9]
    strip = lambda results: [(r.seed, r.success, r.goal_achieved_steps, r.episode_return, r.length) for r in results]  # noqa: E731
    assert strip(serial) == strip(parallel)
    assert all(r.success for r in serial)


def test_workers_must_be_positive():
    with pytest.raises(ValueError, match="at least 1"):
        run_episodes(EnvConfig(task="door", camera=None), load_expert("door"), [0], workers=0)


def test_seed_bootstrap_interval():
    from dexvil.evaluate import seed_bootstrap_interval

    low, high = seed_bootstrap_interval([0.5], [100])  # one seed: the episode bootstrap, ≈ Wald ±0.098
    assert 0.39 < low < 0.42 and 0.58 < high < 0.61
    spread = seed_bootstrap_interval([0.2, 0.5, 0.8], [100, 100, 100])
    assert spread[0] < 0.3 and spread[1] > 0.7, "the spread between seeds widens the interval"
    assert seed_bootstrap_interval([1.0, 1.0], [50, 50]) == (1.0, 1.0)
    assert seed_bootstrap_interval([0.3, 0.6], [10, 20], seed=1) == seed_bootstrap_interval([0.3, 0.6], [10, 20], seed=1)
    with pytest.raises(ValueError, match="one episode count per seed"):
        seed_bootstrap_interval([0.5, 0.5], [10])
