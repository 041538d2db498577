"""Expert demonstrations, collected in parallel into an HDF5 dataset, resumably.

Episode i of a collection uses seed `seed + i`, whichever worker runs it; a
finished episode is durable before the next is counted, and rerunning the same
collection records only what is missing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from tqdm import tqdm

from dexvil.core.choices import check as check_choice
from dexvil.core.config import CollectConfig
from dexvil.core.errors import ConfigError
from dexvil.core.protocol import TRAIN
from dexvil.core.shifts import Level
from dexvil.core.tasks import get_task
from dexvil.data.hdf5 import DemoWriter
from dexvil.execution.workers import report_above, run_jobs
from dexvil.experts import load_expert
from dexvil.sim.env import check_camera, env_from_config
from dexvil.sim.recording import RecordSpec, record_episode


@dataclass(frozen=True)
class CollectReport:
    path: Path
    episodes: int
    """Episodes finished in the file (kept + rejected), out of the requested number."""
    kept: int
    rejected: int
    recorded_now: int
    frames_now: int
    seconds: float
    source_success_rate: float | None
    """Expert success over the episodes recorded by this run."""

    @property
    def frames_per_second(self) -> float:
        return self.frames_now / self.seconds if self.seconds else 0.0

    def describe(self, config: CollectConfig) -> str:
        """One line: episodes finished and kept, what this run recorded, how fast, the expert's success."""
        rate = "n/a" if self.source_success_rate is None else f"{self.source_success_rate:.2f}"
        rejected = f", {self.rejected} rejected by --only-success" if config.only_success else ""
        finished = (f"{self.kept}/{config.episodes} episodes kept of {self.episodes} finished{rejected}"
                    if config.top_up else f"{self.episodes}/{config.episodes} episodes finished, {self.kept} kept{rejected}")
        return (f"{self.path}: {finished}; "
                f"this run recorded {self.recorded_now} episodes, {self.frames_now} frames in {self.seconds:.1f} s "
                f"({self.frames_per_second:.0f} frames/s), expert success {rate}; "
                f"file {self.path.stat().st_size / 2**20:.1f} MiB")


def collect(config: CollectConfig, *, progress: bool = True) -> CollectReport:
    """Collect `config.episodes` expert episodes into `config.out` (resuming an existing file)."""
    _check(config)
    expert = load_expert(config.task, config.variant)
    spec = RecordSpec(actor=expert, labeller=expert, cameras=tuple(config.cameras),
                      action_noise=config.action_noise, source="expert")
    start = time.perf_counter()
    recorded, frames, successes = 0, 0, 0
    with DemoWriter(config.out, config.env_args(), compression=config.compression) as writer:
        writer.ensure_attr("collection", config.collection_args())
        done = len(writer.done_indices())  # with --top-up, more than --episodes
        bar = tqdm(total=max(config.episodes, done), initial=done, desc=f"collect {config.task}",
                   unit="ep", disable=not progress, dynamic_ncols=True)
        try:
            while todo := _todo(config, writer):  # one pass, or with --top-up until enough are kept
                bar.total = len(writer.done_indices()) + len(todo)
                for seed, episode in run_jobs(
                    record_episode, partial(env_from_config, config.env_config()), spec, todo,
                    workers=config.workers, key_name="episode with seed", on_failure=report_above(bar),
                ):
                    index = seed - config.seed
                    if config.only_success and not episode.episode_success:
                        writer.reject(index)
                    else:
                        writer.write(index, episode)
                    recorded += 1
                    successes += episode.episode_success
                    frames += episode.num_samples * len(config.cameras)
                    bar.update(1)
                    bar.set_postfix(frames_per_s=f"{frames / (time.perf_counter() - start):.0f}",
                                    kept=writer.num_demos)
        except KeyboardInterrupt:
            writer.close()  # counts an episode whose write the interrupt cut short after it was on disk
            raise KeyboardInterrupt(
                f"interrupted: {len(writer.done_indices())} of {config.episodes} episodes are saved in "
                f"{config.out}; rerun the same command to resume."
            ) from None
        finally:
            bar.close()
        kept, finished = writer.num_demos, len(writer.done_indices())
    return CollectReport(
        path=Path(config.out),
        episodes=finished,
        kept=kept,
        rejected=finished - kept,
        recorded_now=recorded,
        frames_now=frames,
        seconds=time.perf_counter() - start,
        source_success_rate=successes / recorded if recorded else None,
    )


_TOP_UP_LIMIT = 10
"""--top-up rolls out at most this many times --episodes."""


def _todo(config: CollectConfig, writer: DemoWriter) -> list[int]:
    """The seeds still to roll out: episodes 0 … episodes−1 not in the file, or with --top-up as many as the file
    lacks kept episodes, the earliest seeds first (so the file never holds more than --episodes kept)."""
    done = writer.done_indices()
    if not config.top_up:
        return [config.seed + i for i in range(config.episodes) if i not in done]
    missing = config.episodes - writer.num_demos
    if missing <= 0:
        return []
    end = max(config.episodes, max(done, default=-1) + 1)
    todo = [i for i in range(end) if i not in done][:missing]
    todo += range(end, end + missing - len(todo))
    if todo[-1] >= _TOP_UP_LIMIT * config.episodes:
        raise ConfigError(f"The {config.variant} expert solved {writer.num_demos} of {len(done)} {config.task} "
                          f"episodes from seed {config.seed}, too few to keep {config.episodes} within "
                          f"{_TOP_UP_LIMIT}× as many: ask for fewer episodes, or collect without --only-success.")
    TRAIN.check(config.seed, todo[-1] + 1, "The topped-up collection")
    return [config.seed + i for i in todo]


def _check(config: CollectConfig) -> None:
    spec = get_task(config.task)
    if config.episodes < 1:
        raise ConfigError(f"Collect at least 1 episode, got {config.episodes}.")
    if not config.cameras:
        raise ConfigError("Name at least one camera to record.")
    for camera in config.cameras:
        check_camera(spec, camera)
    if config.action_noise < 0:
        raise ConfigError(f"Action noise is a standard deviation (>= 0), got {config.action_noise}.")
    TRAIN.check(config.seed, config.episodes, "The collection")
    if config.top_up and not config.only_success:
        raise ConfigError("--top-up rolls out more episodes in place of rejected ones: give it with --only-success.")
    config.env_config()  # a clear error for an unknown shift factor, before anything is written
    check_choice(Level, config.randomize_level, "shift level")
