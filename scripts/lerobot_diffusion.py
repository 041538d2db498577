"""LeRobot's own DiffusionPolicy on dexvil's few demonstrations, scored by dexvil's evaluation on the test seeds.

    python scripts/lerobot_diffusion.py --task door --demos FEW/few-demo/door/demos/seed0.hdf5 \
        --out FEW/lerobot-diffusion/door/seed0 [--steps 9600] [--batch-size 64] [--episodes 200] [--workers 2]

Runs in the side venv `scripts/lerobot_diffusion.sh` builds (LeRobot's current release with dexvil beside it),
resumably, in three steps: `dexvil dataset export --format lerobot` of the demonstrations (OUT/dataset), LeRobot's
own training script `lerobot-train` (OUT/train; resumed from its last checkpoint when rerun), then the final
checkpoint rolled out by `dexvil.jobs.evaluate.evaluate_policy` on the test episodes of dexvil's protocol
(`dexvil.core.protocol.TEST`), the seeds every few-demo student is scored on. OUT/result.json holds the success
with its Wilson interval, the training wall time (summed over resumed runs) and the settings; the per-episode
results go to OUT/test_episodes.json, so a paired difference against a dexvil student on the same episodes can be
taken. The policy sees what LeRobot's dataset gives it: the newest `vil_camera` frame and `observation.state`
(proprioception); LeRobot's diffusion policy has no input for `observation.touch`.

LeRobot's defaults are kept but for what this comparison fixes: no ImageNet weights (no download; Chi et al.
train the ResNet-18 from scratch with group norm, as here), a 16-step chunk executed 8 steps at a time and a
76² random crop of the 84² frames (Chi et al.'s robomimic image setting, and dexvil's chunk), DDIM with 10 steps
to act, and the U-Net's channels (`--down-dims`), all as dexvil's diffusion policy has them, so that the two differ
in their encoders (LeRobot: a ResNet-18 per camera with spatial softmax; dexvil: the paper's small CNN) and
training recipes; LeRobot's own U-Net (512, 1024, 2048: 266 M parameters in all) is too slow to train on a CPU
(the step times measured are in docs/training.md).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from dexvil.core.config import EnvConfig
from dexvil.core.protocol import TEST
from dexvil.export.lerobot import export_lerobot
from dexvil.jobs.evaluate import evaluate_policy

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


def train(dataset: Path, out: Path, clock: Path, args: argparse.Namespace) -> float:
    """LeRobot's training script to `args.steps` steps (resumed from its last checkpoint); returns its training
    wall time in seconds, summed in `clock` over every call (an interrupted one too)."""
    seconds = json.loads(clock.read_text()) if clock.is_file() else 0.0
    last = out / "checkpoints" / "last" / "pretrained_model"
    if (out / "done").is_file():
        return seconds
    if last.is_dir():
        command = ["lerobot-train", f"--config_path={last / 'train_config.json'}", "--resume=true"]
    else:
        command = ["lerobot-train", f"--dataset.repo_id=dexvil/{args.task}", f"--dataset.root={dataset}",
                   "--policy.type=diffusion", "--policy.device=cpu", "--policy.push_to_hub=false",
                   "--policy.pretrained_backbone_weights=null", "--policy.use_group_norm=true",
                   "--policy.horizon=16", "--policy.n_action_steps=8", "--policy.crop_shape=[76,76]",
                   "--policy.noise_scheduler_type=DDIM", "--policy.num_inference_steps=10",
                   f"--policy.down_dims=[{args.down_dims}]", f"--steps={args.steps}",
                   f"--batch_size={args.batch_size}", f"--seed={args.seed}", "--num_workers=1",
                   f"--save_freq={args.save_every}", "--log_freq=50", "--wandb.enable=false", f"--output_dir={out}"]
    start = time.perf_counter()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # so that the clock below counts a killed run too
    try:
        subprocess.run([str(Path(sys.executable).parent / command[0]), *command[1:]], check=True)
    finally:
        seconds += time.perf_counter() - start
        clock.write_text(json.dumps(seconds))
    (out / "done").write_text("")
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--demos", type=Path, required=True, help="dexvil HDF5 of the demonstrations (84², vil_camera)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--steps", type=int, default=9600, help="gradient steps (default: dexvil's few-demo run's, "
                        "300 epochs of 10 demonstrations at batch 64)")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--down-dims", default="64,128,256",
                        help="the U-Net's channels (default: dexvil's diffusion policy's; LeRobot's: 512,1024,2048)")
    parser.add_argument("--save-every", type=int, default=500, help="steps between checkpoints (resume points)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=200, help="test episodes from the protocol's first test seed")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    os.environ.update(HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", WANDB_MODE="disabled")
    os.environ.setdefault("HF_HOME", str(args.out / "hf"))
    if (args.out / "result.json").is_file():
        print(f"{args.out / 'result.json'} is there already: delete it to score the checkpoint again.")
        return
    args.out.mkdir(parents=True, exist_ok=True)
    dataset = args.out / "dataset"
    if not dataset.is_dir():
        export_lerobot(args.demos, dataset, cameras=(CAMERA,), progress=False)
    seconds = train(dataset, args.out / "train", args.out / "train_seconds.json", args)
    env = EnvConfig(task=args.task, camera=CAMERA, size=84, frames=1)
    checkpoint = args.out / "train" / "checkpoints" / "last" / "pretrained_model"
    summary, results = evaluate_policy(env, LeRobotStudent(checkpoint), args.episodes, seed=TEST.first,
                                       workers=args.workers)
    from importlib.metadata import version

    episodes = [{"seed": r.seed, "success": r.success, "goal_achieved_steps": r.goal_achieved_steps,
                 "steps": r.length} for r in results]
    (args.out / "test_episodes.json").write_text(json.dumps(episodes, indent=1))
    result = {"task": args.task, "name": "lerobot-diffusion", "seed": args.seed, "lerobot": version("lerobot"),
              "demos": str(args.demos), "steps": args.steps, "batch_size": args.batch_size,
              "down_dims": [int(d) for d in args.down_dims.split(",")], "train_seconds": seconds,
              "test": {"success_rate": summary.success_rate, "success_ci95": list(summary.success_ci95),
                       "episodes": summary.episodes, "seeds": [TEST.first, TEST.first + args.episodes - 1]}}
    (args.out / "result.json").write_text(json.dumps(result, indent=1))
    print(f"{args.task}: LeRobot DiffusionPolicy, {args.steps} steps in {seconds / 60:.0f} min of training: "
          f"{summary.success_rate:.3f} ({summary.success_ci95[0]:.3f}-{summary.success_ci95[1]:.3f}) "
          f"on {summary.episodes} test episodes")


if __name__ == "__main__":
    main()
