"""Roll out any policy in `VisualHandEnv`s, in parallel worker processes.

Workers (see `dexvil.execution.workers`) build their env once; episode i of a call runs
with `seeds[i]` whichever worker takes it, so results do not depend on the
number of workers.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from functools import partial
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from dexvil.core.config import EnvConfig
from dexvil.execution.workers import report_above, run_jobs
from dexvil.sim.env import VisualHandEnv, env_from_config


class Policy(Protocol):
    """What rollouts need of a policy (experts, students and mixtures alike).

    `act` receives the env's observation plus the expert's compact state under
    "state"; each policy reads the keys it is allowed to see.
    """

    def reset(self) -> None: ...

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray: ...


@dataclass(frozen=True)
class EpisodeResult:
    seed: int
    success: bool
    goal_achieved_steps: int
    episode_return: float
    length: int
    seconds: float


StepCallback = Callable[[Mapping[str, np.ndarray], np.ndarray, Mapping[str, Any]], None]


def run_episode(
    env: VisualHandEnv, policy: Policy, seed: int, on_step: StepCallback | None = None
) -> EpisodeResult:
    """One episode from `env.reset(seed=seed)` to the horizon.

    `on_step(obs, action, info)` sees every observation the policy acted on.
    """
    start = time.perf_counter()
    obs, info = env.reset(seed=seed)
    policy.reset()
    total, length, done = 0.0, 0, False
    while not done:
        action = policy.act({**obs, "state": info["state"]})
        if on_step is not None:
            on_step(obs, action, info)
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        length += 1
        done = terminated or truncated
    return EpisodeResult(
        seed=seed,
        success=bool(info["episode_success"]),
        goal_achieved_steps=int(info["goal_achieved_steps"]),
        episode_return=total,
        length=length,
        seconds=time.perf_counter() - start,
    )


def run_episodes(
    env_config: EnvConfig,
    policy: Policy,
    seeds: Iterable[int],
    *,
    workers: int = 1,
    progress: bool = True,
    description: str = "episodes",
) -> list[EpisodeResult]:
    """Run one episode per seed with `workers` processes; results in seed order."""
    seeds = list(seeds)
    results: dict[int, EpisodeResult] = {}
    with tqdm(total=len(seeds), desc=description, unit="ep", disable=not progress, dynamic_ncols=True) as bar:
        for seed, result in run_jobs(
            run_episode, partial(env_from_config, env_config), policy, seeds, workers=workers, key_name="episode with seed", on_failure=report_above(bar)
        ):
            results[seed] = result
            bar.update(1)
            bar.set_postfix(success=f"{np.mean([r.success for r in results.values()]):.2f}")
    return [results[seed] for seed in seeds]
