"""DAgger (the paper's Algorithm 1): roll out a β-mixture of expert and student, label every visited
state with the expert, aggregate, retrain the student, decay β.

A run folder holds the aggregated dataset (`data.hdf5`), the BC run files
(config.json, metrics.jsonl, checkpoint/) and `dagger.jsonl`, one line per
finished round. Every stage is resumable: a round's rollouts resume by
episode (seeds fixed by round and index), its training by epoch, and a
finished round is never redone.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path

from tqdm import tqdm

from dexvil.algos import TrainResult, algorithm_options, compose, read_dataset_env_args, trainer_options
from dexvil.algos.bc import fit
from dexvil.algos.configs import DaggerConfig
from dexvil.algos.lifecycle import Lifecycle
from dexvil.core.config import PolicyOptions, RunConfig, TrainConfig
from dexvil.core.errors import ConfigError
from dexvil.core.shifts import parse_factors
from dexvil.data.hdf5 import (
    DemoWriter,
    completed_demos,
    demo_index,
    open_hdf5,
    rejected_episodes,
)
from dexvil.data.metrics import (
    DAGGER_ROUNDS,
    METRICS,
    TENSORBOARD,
    MetricsLog,
    RoundRecord,
    last_record,
    read_rounds,
)
from dexvil.execution.workers import report_above, run_jobs
from dexvil.experts import load_expert
from dexvil.jobs.collect import CollectConfig
from dexvil.networks.policy import (
    CHECKPOINT,
    CheckpointError,
    StudentPolicy,
    checkpoint_dir,
    load_model,
    load_training_state,
    read_run_config,
)
from dexvil.sim.env import env_from_config
from dexvil.sim.recording import RecordSpec, record_episode
from dexvil.sim.rollout import EnvConfig


def train(run: RunConfig, out: Path, *, resume: bool = False, progress: bool = True) -> TrainResult:
    """The registered `dagger` algorithm (always resumes what `out` holds): `run`, composed once from a
    `DaggerConfig`, the student's options and a `TrainConfig`, is each round's run with that round's epochs."""
    history = _run_rounds(run, Path(out), progress)
    last, trainer = history[-1], trainer_options(run)
    return TrainResult(run=Path(out), epochs=last.epochs, steps=last.steps, train_loss=last.train_loss,
                       valid_loss=None, success_rate=last.success_rate, success_ci95=last.success_ci95,
                       eval_episodes=trainer.eval_episodes, train_seconds=last.wall_seconds,
                       shifted_success_rate=last.shifted_success_rate, rounds=len(history),
                       trajectories=last.trajectories)


def run_dagger(
    *,
    config: DaggerConfig,
    out: Path,
    options: PolicyOptions | None = None,
    train: TrainConfig | None = None,
    progress: bool = True,
) -> list[RoundRecord]:
    """Run (or resume) DAgger in `out`; returns one record per round.

    `options` (what the student sees; its camera is what the rollouts render) and `train` (optimiser, device,
    batch size; its epochs are set per round) default to the paper's. `config.init_dataset`
    is round 0's data instead of fresh expert rollouts; `config.init_checkpoint`, a BC run trained on it, is
    round 0's student (evaluated, not retrained).
    """
    return _run_rounds(compose("dagger", config, options or PolicyOptions(), train or TrainConfig()), Path(out),
                       progress)


def _run_rounds(run: RunConfig, out: Path, progress: bool) -> list[RoundRecord]:
    """DAgger's rounds for `run`, resumed from what `out` holds; one record per round."""
    config, train = algorithm_options(run), trainer_options(run)
    if config.rounds < 1 or config.episodes_per_round < 1 or config.epochs_per_round < 1:
        raise ConfigError("rounds, episodes per round and epochs per round must each be at least 1.")
    parse_factors(config.randomize)  # an unknown shift factor is refused before any rollout
    init_dataset = Path(config.init_dataset) if config.init_dataset else None
    init_checkpoint = Path(config.init_checkpoint) if config.init_checkpoint else None
    out.mkdir(parents=True, exist_ok=True)
    if init_checkpoint is not None:
        _adopt_bc_run(init_checkpoint, init_dataset, out)
    dataset = out / "data.hdf5"
    if init_dataset is not None:
        if run.env.task != config.task:
            raise ConfigError(f"--init-dataset holds {run.env.task} episodes, not {config.task}.")
        if not dataset.exists():
            shutil.copyfile(init_dataset, dataset)  # round 0's data: an existing BC dataset
        cameras = tuple(run.dataset_env_args["cameras"])  # new rounds record every camera the dataset has
    else:
        cameras = (run.env.camera,)
    # Rollouts render what the student sees (its camera; its size: the init dataset's, when there is one).
    config = replace(config, size=run.env.size)
    run = replace(run, algo_config=asdict(config))
    _check_resumable(out, config, run.env.camera)
    history = read_rounds(out)
    expert = load_expert(config.task, config.variant)
    collection = CollectConfig(task=config.task, episodes=config.episodes_per_round, out=dataset,
                               cameras=cameras, size=config.size, seed=config.episode_seed, variant=config.variant)
    start = time.perf_counter() - (history[-1].wall_seconds if history else 0.0)
    try:
        for round_index in range(len(history), config.rounds):
            beta = config.schedule.beta(round_index)
            if round_index > 0 or init_dataset is None:
                # Round 0 holds episodes 0…N−1 (or the init dataset's); round k ≥ 1 continues after them.
                first = 0 if round_index == 0 else history[0].next_episode + (round_index - 1) * config.episodes_per_round
                _roll_out(config, collection, expert, round_index, first, beta, out, run.env,
                          train.eval_workers, progress)
            if round_index == 0 and init_checkpoint is not None:
                result = _evaluate_adopted(out, train)
            else:
                base = history[0].epochs if history else config.first_epochs or config.epochs_per_round
                epochs = base + config.epochs_per_round * round_index
                round_run = replace(run, train={**run.train, "epochs": epochs},
                                    dataset_env_args=read_dataset_env_args(dataset))
                result = fit(round_run, dataset, out, resume=(out / "config.json").exists(), progress=progress,
                             schedule_from=history[-1].epochs if history else 0)  # a schedule per round
            with open_hdf5(dataset) as file:
                finished = [demo_index(name) for name in completed_demos(file)] + rejected_episodes(file)
                trajectories = len(completed_demos(file))
            record = RoundRecord(round=round_index, beta=beta, trajectories=trajectories, next_episode=max(finished) + 1,
                                 epochs=result.epochs, steps=result.steps, train_loss=result.train_loss,
                                 success_rate=result.success_rate, success_ci95=result.success_ci95,
                                 wall_seconds=time.perf_counter() - start,
                                 shifted_success_rate=result.shifted_success_rate)
            with MetricsLog(out, DAGGER_ROUNDS, step_key="trajectories", prefix="dagger/",
                            tensorboard=train.tensorboard) as log:
                log.append(record)
            history.append(RoundRecord.from_dict(json.loads(json.dumps(asdict(record)))))  # as a resumed run reads it
            if progress:
                success = "not evaluated" if result.success_rate is None else f"{result.success_rate:.2f}"
                if result.shifted_success_rate is not None:
                    success += f" ({result.shifted_success_rate:.2f} under --eval-shift)"
                tqdm.write(f"round {round_index}: β {beta:.2f}, {trajectories} trajectories, student success {success}")
    except KeyboardInterrupt:
        raise KeyboardInterrupt(
            f"interrupted in round {len(history)}: the finished rounds, that round's finished episodes and its last "
            f"checkpoint are in {out}; rerun the same command to resume."
        ) from None
    return history


RESUMABLE = ("rounds", "eval_episodes", "eval_seed", "workers")
"""The flags a resumed DAgger run may change (its rounds; the trainer's evaluation): they do not change its
finished rounds' data or training."""


def _check_resumable(out: Path, config: DaggerConfig, camera: str) -> None:
    """A clear error where `out` holds a DAgger run whose data-defining options (`config`'s and the camera its
    rollouts render) differ from these."""
    if not (out / "config.json").exists():
        return  # a new run
    stored = read_run_config(out)
    if stored.algo != "dagger":
        return  # round 0 of a run that adopted a BC run: its config.json is that run's
    wanted, held = {**asdict(config), "camera": camera}, {**stored.algo_config, "camera": stored.env.camera}
    changed = [name for name, value in held.items() if name in wanted and name not in RESUMABLE and wanted[name] != value]
    if changed:
        name = changed[0]
        raise ConfigError(
            f"{out} holds a DAgger run with {name} {held[name]!r}, not {wanted[name]!r}: resume it "
            f"with its own settings (`--config {out / 'config.json'}`; only "
            f"{', '.join('--' + option.replace('_', '-') for option in RESUMABLE)} may change), or choose another --out."
        )


def _roll_out(config: DaggerConfig, collection: CollectConfig, expert, round_index: int, first: int, beta: float,
              out: Path, student: EnvConfig, workers: int, progress: bool) -> None:
    """Episodes first … first + N − 1 of the run's dataset (seed = seed + index), with the round's β-mixture."""
    if round_index == 0 or beta >= 1.0:
        actor = expert
    else:
        actor = StudentPolicy.load(out)
    frames = read_run_config(out).env.frames if (out / "config.json").exists() else student.frames  # an adopted run's
    env = EnvConfig(task=config.task, camera=student.camera, size=config.size, frames=frames, touch="raw",
                    shift=parse_factors(config.randomize), shift_level=config.randomize_level)
    others = tuple(camera for camera in collection.cameras if camera != student.camera)
    spec = RecordSpec(actor=actor, labeller=expert, cameras=(student.camera, *others), beta=beta,
                      source=f"dagger round {round_index}")
    with DemoWriter(out / "data.hdf5", collection.env_args()) as writer:
        done = writer.done_indices()
        todo = [config.episode_seed + i for i in range(first, first + config.episodes_per_round) if i not in done]
        with tqdm(total=config.episodes_per_round, initial=config.episodes_per_round - len(todo),
                  desc=f"round {round_index} rollouts (β {beta:.2f})", unit="ep", disable=not progress) as bar:
            for seed, episode in run_jobs(record_episode, partial(env_from_config, env), spec, todo, workers=workers,
                                          key_name="episode with seed", on_failure=report_above(bar)):
                writer.write(seed - config.episode_seed, episode)
                bar.update(1)


def _adopt_bc_run(bc_run: Path, init_dataset: Path | None, out: Path) -> None:
    """Copy a BC run (config, metrics, checkpoint) into `out` as round 0's student, once."""
    if init_dataset is None:
        raise ConfigError("--init-checkpoint needs --init-dataset: the dataset that run was trained on.")
    bc_config = read_run_config(bc_run)
    env_args = read_dataset_env_args(init_dataset)
    if bc_config.dataset_env_args != env_args:
        raise CheckpointError(
            f"{bc_run} was trained on a dataset with {bc_config.dataset_env_args}, but --init-dataset has {env_args}."
        )
    if (out / "config.json").exists():
        return
    shutil.copytree(checkpoint_dir(bc_run), out / CHECKPOINT)  # checkpoint_dir: a clear error if it has none
    if (bc_run / TENSORBOARD).is_dir():
        shutil.copytree(bc_run / TENSORBOARD, out / TENSORBOARD, dirs_exist_ok=True)
    for name in (METRICS, "config.json"):  # config last: it marks the adoption done
        shutil.copyfile(bc_run / name, out / name)


def _evaluate_adopted(out: Path, train: TrainConfig) -> TrainResult:
    """Round 0 from an adopted BC run: its student on the held-out seeds (and under --eval-shift, as every
    evaluation of a run)."""
    run_config, model = load_model(out)
    _, trainer = load_training_state(out)
    scores = Lifecycle(out, run_config, train, main=False, progress=False).evaluate(model, trainer["step"])
    return TrainResult(run=out, epochs=trainer["epoch"], steps=trainer["step"],
                       train_loss=last_record(out / METRICS).get("train_loss"),
                       valid_loss=None, success_rate=scores["success_rate"], success_ci95=scores["success_ci95"],
                       eval_episodes=scores["eval_episodes"], train_seconds=trainer["train_seconds"],
                       shifted_success_rate=scores.get("shifted_success_rate"))
