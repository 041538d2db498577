"""Parallel rollouts give the same episodes as a single process."""

import numpy as np
import pytest

from dexvil.experts import load_expert
from dexvil.sim.rollout import EnvConfig, run_episodes


def test_workers_do_not_change_results():
    config = EnvConfig(task="door", size=32)
    expert = load_expert("door")
    serial = run_episodes(config, expert, [4, 2, 9], workers=1, progress=False)
    parallel = run_episodes(config, expert, [4, 2, 9], workers=2, progress=False)
    assert [r.seed for r in parallel] == [4, 2, 9]
    strip = lambda results: [(r.seed, r.success, r.goal_achieved_steps, r.episode_return, r.length) for r in results]
    assert strip(serial) == strip(parallel)
    assert all(r.success for r in serial)


def test_workers_must_be_positive():
    with pytest.raises(ValueError, match="at least 1"):
        run_episodes(EnvConfig(task="door", camera=None), load_expert("door"), [0], workers=0)


def zero_action(obs):
    """A policy written outside dexvil: a module-level function of the observation."""
    assert set(obs) == {"rgb", "proprio", "touch"}, "the expert's state is not shown"
    return np.zeros(28, np.float32)  # door's 28 actuators


class CountingPolicy:
    """An object with act/reset, counting episodes."""

    def __init__(self):
        self.resets = 0

    def reset(self):
        self.resets += 1

    def act(self, obs):
        return np.zeros(24, np.float32)


def test_evaluate_any_policy_in_parallel_with_video(tmp_path):
    from dexvil.jobs.evaluate import evaluate

    summary, results = evaluate(zero_action, "door", episodes=3, seed=7, workers=2, size=32, progress=False,
                                video=tmp_path / "door.mp4", video_episodes=1)
    assert [r.seed for r in results] == [7, 8, 9] and summary.episodes == 3
    assert summary.success_rate == 0.0 and summary.success_ci95 == pytest.approx((0.0, 0.5615), abs=1e-4)
    assert (tmp_path / "door.mp4").stat().st_size > 1000
    counting = CountingPolicy()
    evaluate(counting, "pen", episodes=2, workers=1, size=32, progress=False)
    assert counting.resets == 2
    with pytest.raises(ValueError, match="cannot be sent to worker processes .*define it at module level"):
        evaluate(lambda obs: np.zeros(24), "door", episodes=2, workers=2, size=32, progress=False)
    with pytest.raises(TypeError, match="Expected a callable .* or an object with act"):
        evaluate(42, "door", episodes=1)


def test_wilson_interval_against_hand_computed_values():
    from dexvil.jobs.evaluate import summarize, wilson_interval

    # 27/50: centre (0.54 + z²/100) / (1 + z²/50) = 0.5372, half-width 1.96·√(0.54·0.46/50 + z²/10⁴) / 1.0768 = 0.1332
    assert wilson_interval(27, 50) == pytest.approx((0.4040, 0.6703), abs=2e-4)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=2e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=2e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    from dexvil.sim.rollout import EpisodeResult

    results = [EpisodeResult(seed=i, success=i < 27, goal_achieved_steps=30, episode_return=1.0, length=200,
                             seconds=0.5) for i in range(50)]
    assert summarize(results).success_ci95 == wilson_interval(27, 50) and summarize(results).success_rate == 0.54
