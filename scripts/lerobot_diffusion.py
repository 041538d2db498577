"""LeRobot's own DiffusionPolicy on the few-demo sweep's demonstrations, scored by dexvil as its students are.

    python scripts/lerobot_diffusion.py --task door --sweep FEW [--down-dims 64,128,256] [--workers 2]

Runs in the side venv `scripts/lerobot_diffusion.sh` builds (LeRobot's current release with dexvil beside it), as
a run of the few-demo sweep in FEW (`dexvil reproduce few-demo --out FEW`), resumably:

1. seed 0's 10 demonstrations (FEW/few-demo/TASK/demos/seed0.hdf5, collected as the sweep collects them when
   missing), exported with `dexvil dataset export --format lerobot`;
2. LeRobot's own training script `lerobot-train` for the gradient steps of the sweep's `cpu-long` budget (its epochs
   over these demonstrations at its batch size), a checkpoint wherever the sweep's runs are evaluated, resumed
   from the last checkpoint when rerun;
3. every checkpoint rolled out by dexvil's evaluation on the validation episodes the sweep's runs are evaluated
   on (the curve, and the protocol's number: the mean of the 5 best), the last one on the sweep's test episodes
   beside the expert on the same episodes.

It writes FEW/few-demo/TASK/lerobot-diffusion/seed0/result.json and test_episodes.json in the sweep's own format,
so `dexvil plot FEW` puts it in the few-demo table and figure, and a paired difference against a dexvil student
on the same test episodes can be taken; LeRobot's files stay in its run/ folder. The policy sees the newest
`vil_camera` frame and `observation.state` (proprioception): LeRobot's diffusion policy has no input for touch.

LeRobot's defaults are kept but for what this comparison fixes: no ImageNet weights (no download; Chi et al.
train the ResNet-18 from scratch with group norm, as here), the few-demo diffusion recipe's objective, chunk and
executed steps (`FewDemo.recipes`: the clean chunk predicted, chunks of 4, 3 executed; LeRobot has no EMA), a
random crop 8 pixels smaller than the frames (76² of 84²: Chi et al.'s robomimic image setting), DDIM with 10
steps to act, and the U-Net's channels (`--down-dims`), all as dexvil's diffusion runs have them, so that the two
differ in their encoders (LeRobot: a ResNet-18 per camera with spatial softmax; dexvil: the paper's small CNN) and
training recipes; LeRobot's own U-Net (512, 1024, 2048: 266 M parameters in all) is too slow to train on a CPU
(the step times measured are in docs/training.md).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict
from importlib.metadata import version
from pathlib import Path

import numpy as np
import torch

from dexvil.core.config import EnvConfig, TrainConfig
from dexvil.core.jsonio import read_json, write_json
from dexvil.core.protocol import TEST, seed_ranges
from dexvil.core.provenance import source_commit
from dexvil.data.hdf5 import episode_lengths, open_hdf5
from dexvil.experiments.plan import BUDGETS, LEROBOT_REFERENCE, RESULT, FewDemo
from dexvil.experiments.reproduce import best_of, collect_few_demos, write_test_episodes
from dexvil.export.lerobot import export_lerobot
from dexvil.jobs.evaluate import evaluate_policy
from dexvil.networks.configs import DiffusionOptions

CAMERA = "vil_camera"


class LeRobotStudent:
    """A LeRobot policy checkpoint as dexvil's rollouts call a policy (`reset`, `act`), loaded where it first acts
    (so only its path is sent to worker processes)."""

    def __init__(self, checkpoint: Path) -> None:
        self.checkpoint = checkpoint
        self.loaded: tuple | None = None

    def __getstate__(self) -> dict:
        return {"checkpoint": self.checkpoint, "loaded": None}

    def _load(self) -> tuple:
        if self.loaded is None:
            from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
            from lerobot.policies.factory import make_pre_post_processors

            torch.set_num_threads(1)  # one per worker, as dexvil's own students act
            policy = DiffusionPolicy.from_pretrained(str(self.checkpoint)).eval()
            preprocess, postprocess = make_pre_post_processors(
                policy.config, pretrained_path=str(self.checkpoint),
                preprocessor_overrides={"device_processor": {"device": "cpu"}})
            self.loaded = policy, preprocess, postprocess
        return self.loaded

    def reset(self) -> None:
        self._load()[0].reset()

    def act(self, obs: dict) -> np.ndarray:
        policy, preprocess, postprocess = self._load()
        frame = torch.from_numpy(np.ascontiguousarray(obs["rgb"][-1])).permute(2, 0, 1)[None].float().div_(255.0)
        observation = {f"observation.images.{CAMERA}": frame,
                       "observation.state": torch.from_numpy(obs["proprio"])[None].float(), "task": [""]}
        with torch.inference_mode():
            action = policy.select_action(preprocess(observation))
        return postprocess(action)[0].numpy()


def train(dataset: Path, run: Path, task: str, settings: FewDemo, steps: int, save_every: int,
          down_dims: str) -> dict:
    """LeRobot's training script to `steps` steps (resumed from its last checkpoint). Returns run/clock.json: the
    training wall time summed over calls (a killed one too) and the time at which each checkpoint was written."""
    out, clock_file = run / "train", run / "clock.json"
    clock = read_json(clock_file, "delete it to time the training anew") if clock_file.is_file() else \
        {"seconds": 0.0, "checkpoints": {}, "done": False}
    if clock["done"]:
        return clock
    last = out / "checkpoints" / "last" / "pretrained_model"
    if last.is_dir():
        command = [f"--config_path={last / 'train_config.json'}", "--resume=true"]
    else:
        command = [f"--dataset.repo_id=dexvil/{task}", f"--dataset.root={dataset}", "--policy.type=diffusion",
                   "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.pretrained_backbone_weights=null",
                   "--policy.use_group_norm=true", *_recipe_flags(settings),
                   f"--policy.crop_shape=[{settings.size - 8},{settings.size - 8}]",
                   "--policy.noise_scheduler_type=DDIM",
                   "--policy.num_inference_steps=10", f"--policy.down_dims=[{down_dims}]", f"--steps={steps}",
                   f"--batch_size={settings.batch_size}", "--seed=0", "--num_workers=1", f"--save_freq={save_every}",
                   "--log_freq=50", "--wandb.enable=false", f"--output_dir={out}"]
    start, started = time.perf_counter(), time.time()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # so that the clock below counts a killed run too
    try:
        subprocess.run([str(Path(sys.executable).parent / "lerobot-train"), *command], check=True)
        clock["done"] = True
    finally:
        for checkpoint in _checkpoints(out):  # one written by a run killed with no time to count: its start's time
            written = (checkpoint / "model.safetensors").stat().st_mtime
            clock["checkpoints"].setdefault(checkpoint.parent.name, clock["seconds"] + max(0.0, written - started))
        clock["seconds"] += time.perf_counter() - start
        write_json(clock_file, clock)
    return clock


def _recipe_flags(settings: FewDemo) -> list[str]:
    """LeRobot's flags for dexvil's diffusion recipe in the few-demo budget: what the U-Net predicts, the chunk and
    the actions executed from it (LeRobot's chunk starts at the older of its 2 observation steps, so it drops
    horizon − executed − 1 last frames of each episode from its samples, as its default 16/8 drops 7)."""
    options = DiffusionOptions(**dict(settings.recipe("diffusion").options))  # the class's defaults where it is silent
    horizon, executed = options.horizon, options.action_steps
    return [f"--policy.horizon={horizon}", f"--policy.n_action_steps={executed}",
            f"--policy.drop_n_last_frames={horizon - executed - 1}", f"--policy.prediction_type={options.prediction}"]


def _checkpoints(out: Path) -> list[Path]:
    """The pretrained_model folders of LeRobot's numbered checkpoints, in step order."""
    return sorted(path / "pretrained_model" for path in (out / "checkpoints").glob("[0-9]*"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--sweep", type=Path, required=True, help="the few-demo sweep's --out")
    parser.add_argument("--budget", default="cpu-long", choices=sorted(BUDGETS),
                        help="the few-demo budget whose demonstrations, steps, evaluations and test episodes to take")
    parser.add_argument("--down-dims", default="64,128,256",
                        help="the U-Net's channels (default: dexvil's diffusion policy's; LeRobot's: 512,1024,2048)")
    parser.add_argument("--workers", type=int, default=2, help="rollout processes")
    args = parser.parse_args()
    os.environ.update(HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", WANDB_MODE="disabled")
    budget, folder = BUDGETS[args.budget], args.sweep / "few-demo" / args.task / LEROBOT_REFERENCE / "seed0"
    settings, run = budget.few_demo, folder / "run"
    if (folder / RESULT).is_file():
        print(f"{folder / RESULT} is there already: delete it to score the run again.")
        return
    os.environ.setdefault("HF_HOME", str(run / "hf"))
    demos = collect_few_demos(args.task, 0, budget, args.sweep)
    with open_hdf5(demos) as file:
        per_epoch = math.ceil(sum(episode_lengths(file, "all")) / settings.batch_size)  # as dexvil's loop counts them
    if not (run / "dataset").is_dir():
        export_lerobot(demos, run / "dataset", cameras=(CAMERA,), progress=False)
    clock = train(run / "dataset", run, args.task, settings, settings.epochs * per_epoch,
                  settings.eval_every * per_epoch, args.down_dims)

    env = EnvConfig(task=args.task, camera=CAMERA, size=settings.size, frames=1)
    curve_file, eval_seed = run / "curve.json", TrainConfig().eval_seed
    curve = read_json(curve_file, "delete it to evaluate the checkpoints again") if curve_file.is_file() else []
    for checkpoint in _checkpoints(run / "train")[len(curve):]:
        summary, _ = evaluate_policy(env, LeRobotStudent(checkpoint), settings.eval_episodes, seed=eval_seed,
                                     workers=args.workers, progress=False)
        steps = int(checkpoint.parent.name)
        evaluating = sum(point["eval_seconds"] for point in curve) + summary.episodes * summary.seconds_per_episode
        curve.append({"epoch": round(steps / per_epoch, 2), "steps": steps, "trajectories": settings.demos,
                      "wall_seconds": clock["checkpoints"][checkpoint.parent.name] + evaluating,
                      "success_rate": summary.success_rate, "eval_episodes": summary.episodes,
                      "eval_seconds": summary.episodes * summary.seconds_per_episode})
        write_json(curve_file, curve)
        print(f"{args.task} {LEROBOT_REFERENCE} step {steps}: {summary.success_rate:.2f} of {summary.episodes} "
              "validation episodes", flush=True)

    summary, results = evaluate_policy(env, LeRobotStudent(_checkpoints(run / "train")[-1]), settings.test_episodes,
                                       seed=TEST.first, workers=args.workers)
    expert_rate = write_test_episodes(folder, args.task, budget, args.sweep, [asdict(r) for r in results])
    result = {"experiment": "few-demo", "task": args.task, "name": LEROBOT_REFERENCE, "seed": 0,
              "budget": args.budget,
              "settings": {**asdict(budget), "lerobot": version("lerobot"),
                           "down_dims": [int(d) for d in args.down_dims.split(",")],
                           "eval_episodes": settings.eval_episodes},
              "curve": curve, "success_rate": curve[-1]["success_rate"], "wall_seconds": curve[-1]["wall_seconds"],
              "run_folder": str(run.relative_to(args.sweep)), "size": settings.size, "expert": budget.expert,
              "best5_validation": best_of(curve),
              "test": {"success_rate": summary.success_rate, "success_ci95": list(summary.success_ci95),
                       "episodes": summary.episodes, "seeds": [TEST.first, TEST.first + summary.episodes - 1],
                       "expert_success_rate": expert_rate},
              "provenance": {**source_commit(), "seed_ranges": seed_ranges(),
                             "command": f"bash scripts/lerobot_diffusion.sh {args.task} OUT --budget {args.budget}"}}
    write_json(folder / RESULT, result, indent=1)
    print(f"{args.task}: LeRobot DiffusionPolicy, {curve[-1]['steps']} steps in {clock['seconds'] / 60:.0f} min of "
          f"training: {summary.success_rate:.3f} ({summary.success_ci95[0]:.3f}-{summary.success_ci95[1]:.3f}) on "
          f"{summary.episodes} test episodes; the protocol's number {result['best5_validation']:.2f}")


if __name__ == "__main__":
    main()
