"""The algorithms, by name: each is an options dataclass and `train(run, out, resume, progress) -> TrainResult`.

`dexvil train NAME …` and `dexvil reproduce` find algorithms here; the CLI builds each one's flags from its
options dataclass, its trainer's dataclass and `PolicyOptions`. A new algorithm is a module with its
options and its train function, plus one `register_algorithm` line. Light to import: implementations
named as "module:function" load when a run starts.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dexvil.algos.configs import BCConfig, DaggerConfig, RLConfig, VisualRLConfig
from dexvil.core.config import (
    PolicyOptions,
    RunConfig,
    TrainConfig,
    compose_run_config,
    from_fields,
    task_env_args,
)
from dexvil.core.registry import Registry, resolve


@dataclass(frozen=True)
class TrainResult:
    run: Path
    epochs: int
    """Epochs (BC, DAgger's last round) or PPO iterations."""
    steps: int
    train_loss: float | None
    valid_loss: float | None
    success_rate: float | None
    """Held-out success after the last epoch, when evaluated."""
    success_ci95: tuple[float, float] | None
    eval_episodes: int
    train_seconds: float
    shifted_success_rate: float | None = None
    """The same evaluation under the run's --eval-shift, when it has one."""
    rounds: int | None = None
    """DAgger: rounds finished."""
    trajectories: int | None = None
    """Trajectories learned from, when the algorithm counts them (DAgger, visual RL)."""
    epoch_name: str = "epochs"

    def describe(self) -> str:
        """One line: rounds, trajectories, epochs, steps, training time, loss, held-out success."""
        parts = [] if self.rounds is None else [f"{self.rounds} rounds"]
        parts += [] if self.trajectories is None else [f"{self.trajectories} trajectories"]
        parts.append(f"{self.epochs} {self.epoch_name}, {self.steps} steps in {self.train_seconds:.0f} s of training")
        if self.train_loss is not None and self.train_loss == self.train_loss:
            parts.append(f"train loss {self.train_loss:.3f}")
        if self.success_rate is not None:
            parts.append(f"held-out success {self.success_rate:.2f}")
        if self.shifted_success_rate is not None:
            parts.append(f"{self.shifted_success_rate:.2f} under --eval-shift")
        return ", ".join(parts)


@dataclass(frozen=True)
class Algorithm:
    """A registered algorithm."""

    name: str
    config: type
    """Its options dataclass (the `algo` part of config.json)."""
    train: str | Callable[..., TrainResult]
    """train(run: RunConfig, out: Path, *, resume: bool, progress: bool) -> TrainResult (or "module:function")."""
    trainer: type = TrainConfig
    """The dataclass of its trainer settings (the `train` part)."""
    env_args: str | Callable[[Any], Mapping[str, Any]] = "dexvil.algos:dataset_env_args"
    """env_args(options) -> the frames its student sees: a dataset's env_args, or `task_env_args`."""
    summary: str = ""
    unused: tuple[str, ...] = ()
    """Trainer fields it ignores (left off its CLI flags)."""


ALGORITHMS: Registry[Algorithm] = Registry("algorithm")


def register_algorithm(name: str, config: type, train: str | Callable[..., TrainResult], **details: Any) -> Algorithm:
    """Make `name` trainable by `train_run`, `dexvil train NAME` and the sweeps (details: `Algorithm`'s fields)."""
    return ALGORITHMS.register(name, Algorithm(name, config, train, **details))


def compose(name: str, options: Any, student: PolicyOptions, trainer: Any) -> RunConfig:
    """The run config of algorithm `name` with these options, student and trainer settings."""
    algorithm = ALGORITHMS.get(name)
    return compose_run_config(name, options, student, trainer, resolve(algorithm.env_args)(options))


def train_run(run: RunConfig, out: Path, *, resume: bool = False, progress: bool = True) -> TrainResult:
    """Train (or resume) `run` with its algorithm in `out`, its seeds checked first (`dexvil.core.protocol`)."""
    check_seeds(run)
    return resolve(ALGORITHMS.get(run.algo).train)(run, Path(out), resume=resume, progress=progress)


def check_seeds(run: RunConfig) -> None:
    """Refuse a run whose per-round evaluation leaves the validation range or whose DAgger rollouts leave the
    training range: no choice reads a test seed."""
    from dexvil.core.protocol import TRAIN, VALIDATION

    options, trainer = algorithm_options(run), trainer_options(run)
    if getattr(trainer, "eval_episodes", 0):
        VALIDATION.check(trainer.eval_seed, trainer.eval_episodes, "The per-round evaluation")
    if isinstance(options, DaggerConfig):
        TRAIN.check(options.episode_seed, options.rounds * options.episodes_per_round, "DAgger's rollouts")


def algorithm_options(run: RunConfig) -> Any:
    """The run's algorithm options as its registered dataclass."""
    return from_fields(ALGORITHMS.get(run.algo).config, run.algo_config)


def trainer_options(run: RunConfig) -> Any:
    """The run's trainer settings as its algorithm's trainer dataclass."""
    return from_fields(ALGORITHMS.get(run.algo).trainer, run.train)


def read_dataset_env_args(path: Path | str) -> dict[str, Any]:
    """The env_args of the dataset at `path`."""
    from dexvil.data.hdf5 import open_hdf5, read_env_args

    with open_hdf5(Path(path)) as file:
        return read_env_args(file)


def dataset_env_args(options: Any) -> dict[str, Any]:
    """The env_args of the dataset that `options.dataset` names."""
    return read_dataset_env_args(options.dataset)


def _dagger_env_args(options: DaggerConfig) -> Mapping[str, Any]:
    if options.init_dataset:
        return read_dataset_env_args(options.init_dataset)
    return task_env_args(options.task, options.size)


def _rl_env_args(options: VisualRLConfig) -> Mapping[str, Any]:
    return task_env_args(options.task, options.size)


register_algorithm("bc", BCConfig, "dexvil.algos.bc:train", summary="behaviour cloning on --dataset")
register_algorithm("dagger", DaggerConfig, "dexvil.algos.dagger:train", env_args=_dagger_env_args,
                   unused=("epochs",),
                   summary="rounds of β-mixture rollouts labelled by the expert, aggregated")
register_algorithm("visual-rl", VisualRLConfig, "dexvil.algos.visual_rl:train", trainer=RLConfig,
                   env_args=_rl_env_args, summary="PPO on the task's shaped reward (needs dexvil[rl])")
