"""`dexvil demo`: the main job end to end on a small default — the expert, demonstrations, behaviour cloning,
held-out evaluation, a video, the learning curve and a one-paragraph summary (summary.md, summary.json)."""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from dexvil.core.protocol import VALIDATION


@dataclass(frozen=True)
class DemoConfig:
    """The demo's small job (64² frames and 4 epochs keep it to minutes on a laptop's CPU); `dexvil demo`'s
    flags are its fields."""

    task: str = "door"
    """the task"""
    demos: int = 100
    """expert demonstrations to collect"""
    size: int = 64
    """camera frame size in pixels (the demo's small job; 128 elsewhere)"""
    epochs: int = 4
    """training epochs"""
    minutes: float | None = None
    """stop training after the epoch that crosses this many minutes"""
    eval_episodes: int = 50
    """held-out evaluation episodes"""
    workers: int = field(default=1, metadata={"parse": "workers"})
    """parallel worker processes: a number, or auto for this machine's cores"""
    seed: int = 0
    """training seed"""
    out: Path = Path("demo")
    """output folder"""


def run_demo(config: DemoConfig, *, say=print) -> str:
    """Run the demo into `config.out`, telling each of its five stages with `say`; returns the summary paragraph."""
    from dexvil.algos.bc import TrainConfig, train_bc
    from dexvil.core.jsonio import write_json
    from dexvil.experiments.plots import plot_learning_curve
    from dexvil.experts import load_expert
    from dexvil.jobs.collect import CollectConfig, collect
    from dexvil.jobs.evaluate import record_video
    from dexvil.networks.policy import StudentPolicy, read_run_config

    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    say(f"[1/5] fetching and verifying the {config.task} expert")
    load_expert(config.task)
    dataset = out / f"{config.task}_{config.size}px.hdf5"
    say(f"[2/5] collecting {config.demos} expert demonstrations at {config.size}×{config.size} into {dataset}")
    collected = collect(CollectConfig(task=config.task, episodes=config.demos, out=dataset, size=config.size,
                                      workers=config.workers))
    run = out / "bc_run"
    shutil.rmtree(run, ignore_errors=True)
    say(f"[3/5] behaviour cloning (the paper's network, 3 frames, touch + proprio), {config.epochs} epochs, "
        f"then the student on {config.eval_episodes} held-out episodes (validation seeds {VALIDATION.first}+)")
    trained = train_bc(dataset=dataset, out=run, config=TrainConfig(
        epochs=config.epochs, max_minutes=config.minutes, seed=config.seed, eval_episodes=config.eval_episodes,
        eval_seed=VALIDATION.first, eval_workers=config.workers))
    say("[4/5] writing the video and the learning curve")
    run_config = read_run_config(run)
    video = record_video(run_config.env, StudentPolicy.load(run), range(VALIDATION.first, VALIDATION.first + 3),
                         out / f"{config.task}_student.mp4")
    curve = plot_learning_curve(run, out / "learning_curve.png")
    low, high = trained.success_ci95
    minutes = (time.perf_counter() - start) / 60
    device = "the GPU" if run_config.train.get("device") == "cuda" else "this machine"
    paragraph = (
        f"dexvil demo: a visuomotor policy for {config.task} learned by behaviour cloning from "
        f"{collected.kept} expert demonstrations ({config.size}×{config.size} vil_camera frames, 3-frame stacks, "
        f"proprioception and binary touch). After {trained.epochs} epochs ({trained.train_seconds / 60:.1f} min of "
        f"training on {device}), the student succeeds on {trained.success_rate:.0%} of {trained.eval_episodes} "
        f"held-out episodes (95% CI {low:.0%}-{high:.0%}); the expert it imitates succeeds on "
        f"{collected.source_success_rate or 1.0:.0%} of its demonstrations. The whole demo took {minutes:.1f} min. "
        f"Video: {video}; learning curve: {curve}; run: {run}."
    )
    (out / "summary.md").write_text(paragraph + "\n")
    write_json(out / "summary.json", {
        "task": config.task, "demos": collected.kept, "size": config.size, "epochs": trained.epochs,
        "train_seconds": trained.train_seconds, "success_rate": trained.success_rate,
        "success_ci95": trained.success_ci95, "episodes": trained.eval_episodes, "minutes": minutes})
    say(f"[5/5] summary (also in {out / 'summary.md'}):")
    say(paragraph)
    return paragraph
