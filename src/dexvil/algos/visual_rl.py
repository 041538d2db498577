"""Visual RL baseline (the paper's Fig. 4 "Visual-RL"): PPO on the student's own network and observations.

stable-baselines3's PPO (the optional extra `dexvil[rl]`) trains the same
`VisuomotorPolicy` from the task's v0 shaped reward: its CNN and feature layer
are PPO's shared features extractor, the head's hidden layer is the policy's
MLP and the head's output layer its action layer. Proprioception is normalised
by a running mean (SB3's `VecNormalize`). After every PPO iteration the policy
is written back into a `VisuomotorPolicy` checkpoint, so `dexvil eval RUN`,
`dexvil plot RUN` and the held-out success read the same as for BC and DAgger.

A run folder is a BC-style run: config.json, metrics.jsonl (one line per PPO
iteration, with trajectories and wall time), checkpoint/ (model.safetensors of
the student; PPO's networks, optimizer and normaliser in trainer.pt and
optimizer.pt, read weights-only). Rerunning with `resume=True` continues.
"""

from __future__ import annotations

import contextlib
import signal
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from gymnasium import spaces
from torch import nn
from tqdm.auto import tqdm

from dexvil.algos import TrainResult, compose, trainer_options
from dexvil.algos.configs import RLConfig, VisualRLConfig
from dexvil.algos.lifecycle import Lifecycle, open_run
from dexvil.core.config import (
    EnvConfig,
    ModelConfig,
    PolicyOptions,
    RunConfig,
)
from dexvil.core.errors import DexvilError
from dexvil.core.tasks import FRAME_SIZE
from dexvil.execution.devices import resolve_device
from dexvil.execution.memory import keep_freed_memory
from dexvil.execution.workers import compute_threads
from dexvil.networks.models import VisuomotorPolicy
from dexvil.networks.policy import load_training_state

try:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize
except ImportError as error:  # pragma: no cover - depends on the installed extras
    raise DexvilError(
        "The visual RL baseline needs stable-baselines3: pip install 'dexvil[rl]'."
    ) from error

_PROPRIO = "proprio"


class VisuomotorExtractor(BaseFeaturesExtractor):
    """PPO's features: a `VisuomotorPolicy`'s fused image, proprio and touch features."""

    def __init__(self, observation_space: spaces.Dict, model_config: dict) -> None:
        config = ModelConfig.from_dict(model_config)
        model = VisuomotorPolicy(config)
        super().__init__(observation_space, features_dim=model.fused_dim)
        self.model = model

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.model.fuse(obs["rgb"], obs.get(_PROPRIO), obs.get("touch"))


def train(run: RunConfig, out: Path, *, resume: bool = False, progress: bool = True) -> TrainResult:
    """The registered `visual-rl` algorithm: `run`, composed once from a `VisualRLConfig`, the student's options
    and an `RLConfig`, trained as it is (less dropout and a dataset, which PPO's student has not)."""
    return _train(_ppo_student(run), Path(out), resume, progress)


def train_visual_rl(
    *,
    task: str,
    out: Path,
    size: int = FRAME_SIZE,
    options: PolicyOptions | None = None,
    config: RLConfig | None = None,
    resume: bool = False,
    progress: bool = True,
) -> TrainResult:
    """Train (or resume) PPO on `task`'s shaped reward in `out`; returns the final metrics."""
    run = compose("visual-rl", VisualRLConfig(task=task, size=size), options or PolicyOptions(), config or RLConfig())
    return train(run, out, resume=resume, progress=progress)


def _ppo_student(run: RunConfig) -> RunConfig:
    """PPO's student: no dropout (its rollouts use the network in eval mode) and no dataset."""
    return replace(run, model=replace(run.model, dropout=0.0), dataset_env_args={})


def _train(run: RunConfig, out: Path, resume: bool, progress: bool) -> TrainResult:
    """PPO for `run` in `out` (a resumed run's student must be `run`'s)."""
    config, task = trainer_options(run), run.env.task
    device = resolve_device(config.device)
    run_config = open_run(out, run, resume, keep_student=False)
    venv = _vec_env(run_config.env, config)
    ppo = _ppo(venv, run_config.model, config, device)
    progress_state = {"epoch": 0, "step": 0, "timesteps": 0, "trajectories": 0, "train_seconds": 0.0,
                      "wall_seconds": 0.0}
    if resume:
        progress_state = _restore(out, ppo, venv)
    venv.seed(config.seed + progress_state["epoch"])
    counter = _EpisodeCounter()
    per_iteration = config.n_steps * config.envs
    last: dict = {}
    timed = bool(config.max_minutes)  # a wall-time budget: the bar counts training seconds, not timesteps

    def position() -> int:
        return int(progress_state["train_seconds"]) if timed else progress_state["timesteps"]

    bar = tqdm(total=round(60 * config.max_minutes) if timed else config.timesteps, initial=position(),
               desc=f"PPO {task}", unit="s" if timed else "step", disable=not progress, dynamic_ncols=True)
    life = Lifecycle(out, run_config, config, unit="PPO iteration", progress=progress)
    with life.running(lambda: progress_state["epoch"], bar.close, lambda: close_vec_env(venv)):
        while progress_state["timesteps"] < config.timesteps and not life.out_of_time(progress_state["train_seconds"]):
            start = time.perf_counter()
            ppo.learn(per_iteration, callback=counter, reset_num_timesteps=False, progress_bar=False)
            episodes = counter.take()
            progress_state["epoch"] += 1
            progress_state["step"] += config.n_epochs * -(-per_iteration // config.batch_size)
            progress_state["timesteps"] = int(ppo.num_timesteps)
            progress_state["trajectories"] += len(episodes)
            progress_state["train_seconds"] += time.perf_counter() - start
            student = export_student(ppo, venv, run_config.model)
            last = {**{k: progress_state[k] for k in ("epoch", "step", "timesteps", "trajectories", "train_seconds")},
                    "samples": progress_state["timesteps"],
                    "train_loss": ppo.logger.name_to_value.get("train/loss"), "episode_return": _mean([r for r, _ in episodes]),
                    "train_success": _mean([float(s) for _, s in episodes])}
            final = progress_state["timesteps"] >= config.timesteps or life.out_of_time(progress_state["train_seconds"])
            if life.evaluates(progress_state["epoch"], final):
                last |= life.evaluate(student, last["samples"])
            progress_state["wall_seconds"] += time.perf_counter() - start
            last["wall_seconds"] = progress_state["wall_seconds"]
            life.end_epoch(student, ppo.policy.optimizer, _trainer_state(ppo, venv, progress_state), last)
            bar.update(position() - bar.n)
            returns = {} if last["episode_return"] is None else {"return": f"{last['episode_return']:.1f}"}
            bar.set_postfix(episodes=progress_state["trajectories"], **({"steps": progress_state["timesteps"]}
                                                                        if timed else {}), **returns)
    return life.result(last, epochs=progress_state["epoch"], steps=progress_state["step"],
                       train_seconds=progress_state["train_seconds"], trajectories=progress_state["trajectories"],
                       epoch_name="PPO iterations")


def export_student(ppo: PPO, venv: VecNormalize, model_config: ModelConfig) -> VisuomotorPolicy:
    """The PPO policy as a `VisuomotorPolicy` (mean action; proprio normalisation from the running stats)."""
    policy = ppo.policy
    student = VisuomotorPolicy(model_config)
    state = {k: v for k, v in policy.features_extractor.model.state_dict().items() if not k.startswith("head.")}
    hidden, output = policy.mlp_extractor.policy_net[0], policy.action_net
    state |= {"head.0.weight": hidden.weight, "head.0.bias": hidden.bias, "head.2.weight": output.weight,
              "head.2.bias": output.bias, "log_std": policy.log_std}
    if model_config.use_proprio:
        rms = venv.obs_rms[_PROPRIO]
        state |= {"proprio_mean": torch.as_tensor(rms.mean, dtype=torch.float32),
                  "proprio_std": torch.as_tensor(np.sqrt(rms.var + venv.epsilon), dtype=torch.float32)}
    student.load_state_dict({k: v.detach().float().cpu() for k, v in state.items()})
    return student.eval()


def close_vec_env(venv: VecNormalize, grace: float = 5.0) -> None:
    """Stop the env workers however training ended, Ctrl-C in the middle of a step included.

    SB3's own `close()` first reads the answers of a step in flight, and after an interrupt inside `step_wait`
    some of them were already read: it would wait forever. The workers hold nothing a checkpoint needs, so
    each is asked to close, given `grace` seconds, then terminated.
    """
    workers = venv.venv
    if isinstance(workers, SubprocVecEnv) and not workers.closed:
        for remote in workers.remotes:
            with contextlib.suppress(OSError):
                remote.send(("close", None))
        for process in workers.processes:
            process.join(timeout=grace)
            if process.is_alive():
                process.terminate()
                process.join()
        for remote in workers.remotes:
            remote.close()
        workers.closed = True
    venv.close()


# ---------------------------------------------------------------- internals
class _EpisodeCounter(BaseCallback):
    """Collects (return, success) of the episodes that finish during PPO's rollouts."""

    def __init__(self) -> None:
        super().__init__()
        self.episodes: list[tuple[float, bool]] = []

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"]):
            if done:
                self.episodes.append((float(info["episode"]["r"]), bool(info["episode_success"])))
        return True

    def take(self) -> list[tuple[float, bool]]:
        episodes, self.episodes = self.episodes, []
        return episodes


def _make_env(env: EnvConfig):
    from gymnasium.wrappers import RecordEpisodeStatistics

    from dexvil.sim.env import env_from_config
    from dexvil.sim.rewards import ShapedReward

    torch.set_num_threads(1)
    return RecordEpisodeStatistics(ShapedReward(env_from_config(env)))


def _env_factory(env: EnvConfig, in_worker: bool):
    def make():
        if in_worker:  # a terminal's Ctrl-C reaches the whole process group: the main process stops the workers
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        return _make_env(env)

    return make


def _vec_env(env: EnvConfig, config: RLConfig) -> VecNormalize:
    factories = [_env_factory(env, in_worker=config.envs > 1) for _ in range(config.envs)]
    venv = SubprocVecEnv(factories, start_method="spawn") if config.envs > 1 else DummyVecEnv(factories)
    keys = [_PROPRIO] if env.proprio else []
    return VecNormalize(venv, norm_obs=bool(keys), norm_obs_keys=keys or None, norm_reward=True,
                        gamma=config.gamma)


def _ppo(venv: VecNormalize, model_config: ModelConfig, config: RLConfig, device: torch.device) -> PPO:
    hidden = model_config.hidden_dim + sum(model_config.side_dims)  # as `VisuomotorPolicy`'s head
    policy_kwargs = {"features_extractor_class": VisuomotorExtractor,
                     "features_extractor_kwargs": {"model_config": model_config.as_dict()},
                     "net_arch": {"pi": [hidden], "vf": [hidden]}, "activation_fn": nn.Tanh,
                     "share_features_extractor": True, "normalize_images": False}
    if device.type == "cpu":
        torch.set_num_threads(compute_threads())
        keep_freed_memory()
    ppo = PPO("MultiInputPolicy", venv, n_steps=config.n_steps, batch_size=config.batch_size,
              n_epochs=config.n_epochs, learning_rate=config.lr, gamma=config.gamma, gae_lambda=config.gae_lambda,
              clip_range=config.clip_range, ent_coef=config.ent_coef, seed=config.seed, device=device,
              policy_kwargs=policy_kwargs, verbose=0)
    # Its values only (the run's metrics are dexvil's): SB3's default logger makes a temporary folder per learn().
    ppo.set_logger(Logger(folder=None, output_formats=[]))
    return ppo


def _trainer_state(ppo: PPO, venv: VecNormalize, progress_state: dict) -> dict:
    """What a checkpoint needs beside the student to resume PPO: its networks, the normalisers and the counters."""
    rms = venv.obs_rms.get(_PROPRIO) if venv.norm_obs else None
    normaliser = {"ret_mean": float(venv.ret_rms.mean), "ret_var": float(venv.ret_rms.var),
                  "ret_count": float(venv.ret_rms.count)}
    if rms is not None:
        normaliser |= {"obs_mean": torch.as_tensor(rms.mean), "obs_var": torch.as_tensor(rms.var),
                       "obs_count": float(rms.count)}
    return {**progress_state, "ppo_policy": ppo.policy.state_dict(), "normaliser": normaliser}


def _restore(out: Path, ppo: PPO, venv: VecNormalize) -> dict:
    optimizer_state, trainer = load_training_state(out)
    ppo.policy.load_state_dict(trainer.pop("ppo_policy"))
    ppo.policy.optimizer.load_state_dict(optimizer_state)
    normaliser = trainer.pop("normaliser")
    venv.ret_rms.mean, venv.ret_rms.var, venv.ret_rms.count = (normaliser["ret_mean"], normaliser["ret_var"],
                                                               normaliser["ret_count"])
    if "obs_mean" in normaliser:
        rms = venv.obs_rms[_PROPRIO]
        rms.mean, rms.var, rms.count = (normaliser["obs_mean"].numpy(), normaliser["obs_var"].numpy(),
                                        normaliser["obs_count"])
    ppo.num_timesteps = trainer["timesteps"]
    return trainer


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None
