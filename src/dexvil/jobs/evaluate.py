"""Success-rate summaries of rollouts, by each task's own success rule."""

from __future__ import annotations

import hashlib
import pickle
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from dexvil.core.config import EnvConfig
from dexvil.core.errors import ConfigError, CorruptFileError
from dexvil.core.intervals import wilson_interval
from dexvil.core.jsonio import read_json, write_json
from dexvil.jobs.video import write_video
from dexvil.sim.env import env_from_config
from dexvil.sim.rollout import EpisodeResult, Policy, run_episode, run_episodes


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


def evaluate_policy(
    env_config: EnvConfig, policy: Policy, episodes: int, *, seed: int = 10000, workers: int = 1, progress: bool = True
) -> tuple[EvalSummary, list[EpisodeResult]]:
    """Roll `policy` out on seeds seed … seed+episodes-1 (held out from collection's 0, 1, …)."""
    results = run_episodes(env_config, policy, range(seed, seed + episodes), workers=workers, progress=progress,
                           description="eval")
    return summarize(results), results


def evaluate_student(model: Any, env_config: EnvConfig, episodes: int, seed: int, workers: int,
                     progress: bool = False) -> EvalSummary:
    """A network being trained (any registered model type), acting with its mean action, on held-out seeds."""
    from dexvil.networks.policy import StudentPolicy

    return evaluate_policy(env_config, StudentPolicy.snapshot(model), episodes, seed=seed, workers=workers,
                           progress=progress)[0]


def student_video(model: Any, env_config: EnvConfig, seed: int) -> list[np.ndarray]:
    """Frames of the network's episode `seed` (its camera beside a third-person view), for TensorBoard."""
    from dexvil.networks.policy import StudentPolicy

    return video_frames(env_config, StudentPolicy.snapshot(model), [seed], scale=2, fps=25)


class _Onboard:
    """Any policy as dexvil's rollouts call it: a callable or an object with `act` (and maybe `reset`),
    shown the env's observation only (the expert's compact state is left out unless `see_state`)."""

    def __init__(self, policy: Callable[[dict], np.ndarray] | Any, see_state: bool) -> None:
        if not (callable(policy) or callable(getattr(policy, "act", None))):
            raise TypeError(f"Expected a callable (observation dict → action) or an object with act(), "
                            f"got {type(policy).__name__}.")
        self.policy, self.see_state = policy, see_state

    def reset(self) -> None:
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        seen = dict(obs) if self.see_state else {key: value for key, value in obs.items() if key != "state"}
        act = getattr(self.policy, "act", None)
        return np.asarray(act(seen) if callable(act) else self.policy(seen), np.float32)


def evaluate(
    policy: Callable[[dict], np.ndarray] | Any,
    task: str,
    *,
    episodes: int = 100,
    seed: int = 10000,
    workers: int = 1,
    see_state: bool = False,
    video: Path | None = None,
    video_episodes: int = 3,
    progress: bool = True,
    **env_options: Any,
) -> tuple[EvalSummary, list[EpisodeResult]]:
    """Evaluate any policy on `task`'s held-out seeds seed … seed+episodes-1, by the task's success rule.

    `policy` is a callable (observation dict → action) or an object with `act(obs)` and optionally
    `reset()`; it sees the env's observation (`rgb`, `proprio`, `touch`, as `make_env(task, **env_options)`
    makes it: camera, size, frames, touch, proprio, quality, horizon), not the expert's state unless
    `see_state`. With `workers` > 1 it is sent to worker processes, so it must
    pickle (a module-level function or class). `video` also writes the first `video_episodes` episodes
    as MP4 (or GIF). Returns the summary (success rate, Wilson 95% interval) and the per-episode results.
    """
    onboard = _Onboard(policy, see_state)
    if workers > 1:
        try:
            pickle.dumps(onboard)
        except (pickle.PicklingError, AttributeError, TypeError) as error:
            raise ConfigError(f"The policy cannot be sent to worker processes ({error}): define it at module level "
                             "(not a lambda or a local function), or evaluate with workers=1.") from None
    env = EnvConfig(task=task, **env_options)
    summary, results = evaluate_policy(env, onboard, episodes, seed=seed, workers=workers, progress=progress)
    if video is not None:
        record_video(env, onboard, range(seed, seed + min(video_episodes, episodes)), Path(video))
    return summary, results


def evaluate_expert(task: str, variant: str, episodes: int, *, seed: int, workers: int = 1, progress: bool = True,
                    horizon: int | None = None, source: str | None = None) -> tuple[EvalSummary, list[EpisodeResult]]:
    """A compact-state expert on seeds seed … seed+episodes-1 (no rendering: it reads the state)."""
    from dexvil.experts import load_expert

    expert = load_expert(task, variant, source=source)
    results = run_episodes(EnvConfig(task=task, camera=None, horizon=horizon), expert, range(seed, seed + episodes),
                           workers=workers, progress=progress, description=f"{task} expert")
    return summarize(results), results


def expert_report(task: str, variant: str, episodes: int, *, seed: int, workers: int = 1, progress: bool = True,
                  horizon: int | None = None, source: str | None = None) -> dict:
    """`evaluate_expert` as the JSON report `dexvil experts eval` prints (summary and per-episode results)."""
    from dexvil.core.tasks import get_task

    summary, results = evaluate_expert(task, variant, episodes, seed=seed, workers=workers, progress=progress,
                                       horizon=horizon, source=source)
    return {"task": task, "variant": variant, "horizon": horizon or get_task(task).horizon,
            "seeds": [seed, seed + episodes - 1], **summary.as_dict(), "per_episode": [vars(r) for r in results]}


def describe_report(report: dict) -> str:
    """One line of an expert's (`expert_report`) or a run's (`evaluate_run`) report."""
    low, high = report["success_ci95"]
    figures = (f"success {report['success_rate']:.2f} (95% CI {low:.2f}-{high:.2f}) over {report['episodes']} "
               f"episodes, mean return {report['mean_return']:.1f}, {report['seconds_per_episode']:.2f} s/episode")
    if "variant" in report:
        return f"{report['task']} ({report['variant']}, horizon {report['horizon']}): {figures}"
    shift = report.get("shift") or {}
    shifted = f" under {'+'.join(shift['factors'])} ({shift['level']})" if shift.get("factors") else ""
    video = f"; video: {report['video']}" if report.get("video") else ""
    return f"{report['run']} on {report['task']}{shifted}: {figures.replace(' episodes', ' held-out episodes')}{video}"


def evaluate_run(run: Path, episodes: int, *, seed: int = 10000, workers: int = 1, progress: bool = True,
                 reuse: bool = False, shift: Sequence[str] = (), shift_level: str = "easy") -> dict:
    """A trained run's student on held-out seeds seed … seed+episodes-1, under the visual `shift` factors at
    `shift_level` where given (`dexvil.core.shifts`; the same episodes as without, only the picture changes).

    The report (summary, per-episode results, the checkpoint's sha256) is also
    written to RUN/eval_seed<seed>_n<episodes>[_<factors>-<level>].json; `reuse=True` returns that
    file instead when it was made from the same checkpoint.
    """
    from dexvil.networks.policy import StudentPolicy, checkpoint_dir, read_run_config

    run = Path(run)
    shifted = f"_{'+'.join(shift)}-{shift_level}" if shift else ""
    path = run / f"eval_seed{seed}_n{episodes}{shifted}.json"
    weights = hashlib.sha256((checkpoint_dir(run) / "model.safetensors").read_bytes()).hexdigest()
    if reuse and path.is_file():
        try:
            report = read_json(path, "")
        except CorruptFileError:
            report = {}  # a cache: evaluate again
        if report.get("checkpoint_sha256") == weights:
            return report
    config = read_run_config(run)
    env = replace(config.env, shift=tuple(shift), shift_level=shift_level) if shift else config.env
    summary, results = evaluate_policy(env, StudentPolicy.load(run), episodes, seed=seed, workers=workers,
                                       progress=progress)
    report = {"run": str(run), "task": config.env.task, "seeds": [seed, seed + episodes - 1],
              "shift": {"factors": list(env.shift), "level": env.shift_level}, **summary.as_dict(),
              "checkpoint_sha256": weights, "per_episode": [asdict(r) for r in results]}
    write_json(path, report)
    return report


def record_video(
    env_config: EnvConfig, policy: Policy, seeds: Sequence[int], path: Path, *, scale: int = 4,
    third_person: str = "fixed", fps: int = 50,
) -> Path:
    """`video_frames` written as MP4 (or GIF)."""
    return write_video(path, video_frames(env_config, policy, seeds, scale=scale, third_person=third_person,
                                          fps=fps), fps=fps)


def video_frames(
    env_config: EnvConfig, policy: Policy, seeds: Sequence[int], *, scale: int = 4, third_person: str = "fixed",
    fps: int = 50,
) -> list[np.ndarray]:
    """The student's camera beside a third-person view, episode after episode.

    A bar under the frames is green on steps where the goal is achieved and
    turns the episode's verdict colour (green success, red failure) for its last
    half second (at `fps`).
    """
    env = env_from_config(env_config)
    frames: list[np.ndarray] = []
    tail = max(1, fps // 2)
    try:
        for seed in seeds:
            episode, achieved, success = _episode_views(env, policy, seed, third_person, scale)
            for t, frame in enumerate(episode):
                colour = (_GREEN if success else _RED) if t >= len(episode) - tail else (
                    _GREEN if achieved[t] else _GREY)
                bar = np.broadcast_to(colour, (max(4, frame.shape[0] // 16), frame.shape[1], 3))
                frames.append(np.concatenate([frame, bar], 0))
    finally:
        env.close()
    return frames


def _episode_views(env, policy: Policy, seed: int, third_person: str, scale: int):
    """Per step: the student's latest frame beside `third_person`, upscaled; goal achieved; episode success."""
    views: list[np.ndarray] = []
    achieved: list[bool] = []

    def record(obs, action, info) -> None:
        pair = [obs["rgb"][-1], env.render_frame(third_person)]
        views.append(np.concatenate([np.kron(v, np.ones((scale, scale, 1), np.uint8)) for v in pair], 1))
        achieved.append(bool(info["success"]))

    result = run_episode(env, policy, seed, on_step=record)
    return views, achieved, result.success


_GREEN = np.array([40, 200, 60], np.uint8)
_RED = np.array([220, 40, 40], np.uint8)
_GREY = np.array([90, 90, 90], np.uint8)
