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
