"""Train robomimic's BC on a dexvil dataset with robomimic's own train script (`python -m
robomimic.scripts.train`), then evaluate the saved checkpoint with dexvil's parallel held-out evaluation;
prints one table, exits 1 on failure.

Run by scripts/check_robomimic.sh in a side venv holding robomimic 0.3.0 and dexvil. The config comes from
robomimic's `config_factory("bc")`: the dataset's camera image (rgb; random 58×58 crops, ~90 % as robomimic's
image configs crop), proprio and touch (low_dim), a ShallowConv + spatial-softmax visual encoder (ResNet18 is
~7× slower per step on 2 CPU cores), rollouts off, validation on dexvil's valid mask.

Observations are not normalised: robomimic 0.3.0's hdf5_normalize_obs fails on image observations (its dataset
normalises the raw HWC frame with statistics of the processed CHW one: "shape mismatch in @normalize obs").
Touch is trained on as stored, raw (robomimic reads the HDF5 as it is), and the evaluation env gives it raw
too; a binary-contact modality (dexvil's raw > 0, as a custom robomimic Modality) measured no better
(0.15 against 0.21 held-out success, both on noise-free demos).

frame_stack stays 1: robomimic 0.3.0's plain BC trains on the first element of a frame stack only
(`batch["obs"][k][:, 0]`); stacks are used by its BC-Transformer, which measured ~5× slower per step here.
`RobomimicPolicy` stacks observations as robomimic's `FrameStackWrapper` does whenever a checkpoint's
frame_stack is > 1.

usage: python check_robomimic.py DATASET.hdf5 OUT_DIR [--epochs E] [--steps S] [--episodes N] [--workers W]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
import shutil
import subprocess
import sys
import time
from collections import deque
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np
import robomimic.utils.file_utils as FileUtils
import robomimic.utils.obs_utils as ObsUtils
import torch
from robomimic.config import config_factory

from dexvil.jobs.evaluate import evaluate

EXPERIMENT = "dexvil_bc"
DONE = "finished run successfully!"
"""What robomimic's train script prints last when training worked (it exits 0 either way)."""


def build_config(dataset: Path, out: Path, epochs: int, steps: int) -> dict:
    """robomimic's default BC config, set up for a dexvil dataset (its first camera, proprio, raw touch)."""
    with h5py.File(dataset, "r") as file:
        camera = json.loads(file["data"].attrs["env_args"])["cameras"][0]
    config = config_factory("bc")
    with config.values_unlocked():
        config.experiment.name = EXPERIMENT
        config.experiment.validate = True
        config.experiment.rollout.enabled = False
        config.experiment.render_video = False
        config.experiment.epoch_every_n_steps = steps
        config.experiment.validation_epoch_every_n_steps = 10
        config.experiment.save.every_n_epochs = epochs
        config.train.data = str(dataset)
        config.train.output_dir = str(out / "robomimic")
        config.train.hdf5_filter_key = "train"
        config.train.hdf5_validation_filter_key = "valid"
        config.train.hdf5_load_next_obs = False
        config.train.dataset_keys = ["actions"]
        config.train.frame_stack = 1
        config.train.num_epochs = epochs
        config.train.cuda = False
        config.algo.optim_params.policy.learning_rate.initial = 3e-4
        config.observation.modalities.obs.rgb = [f"{camera}_image"]
        config.observation.modalities.obs.low_dim = ["proprio", "touch"]
        rgb = config.observation.encoder.rgb
        rgb.core_kwargs.backbone_class = "ShallowConv"
        rgb.core_kwargs.feature_dimension = 64
        rgb.core_kwargs.pool_class = "SpatialSoftmax"
        rgb.core_kwargs.pool_kwargs.num_kp = 32
        rgb.obs_randomizer_class = "CropRandomizer"
        rgb.obs_randomizer_kwargs.crop_height = rgb.obs_randomizer_kwargs.crop_width = 58
    return config.to_dict()


def train(config_path: Path, log_path: Path) -> None:
    """robomimic's train script on `config_path`, its output in `log_path`; one line per epoch shown."""
    command = [sys.executable, "-m", "robomimic.scripts.train", "--config", str(config_path)]
    phase, epoch, last = "", "", ""
    with open(log_path, "w") as log, subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True
    ) as process:
        for line in process.stdout:
            log.write(line)
            last = line.strip() or last
            if match := re.match(r"(Train|Validation) Epoch (\d+)$", line.strip()):
                phase, epoch = match.groups()
            elif phase and (match := re.match(r'\s*"Loss": ([-\d.e]+)', line)):
                print(f"  epoch {epoch}: {phase.lower()} loss {float(match.group(1)):.4f}", flush=True)
                phase = ""
    if process.returncode != 0 or last != DONE:
        tail = "".join(log_path.read_text().splitlines(keepends=True)[-25:])
        raise RuntimeError(f"robomimic training failed (exit {process.returncode}); "
                           f"end of {log_path}:\n{tail}")


class RobomimicPolicy:
    """A robomimic checkpoint as a dexvil policy: `act(obs)` and `reset()`, picklable to dexvil's workers.

    Its pickled state is the checkpoint path only; each process loads the policy itself (on CPU, one torch
    thread) on first use. dexvil's observation becomes robomimic's: `rgb` (frames, H, W, 3), oldest first,
    as the image key, `proprio` and `touch` under their own names, processed as robomimic's envs process them
    (images to float CHW in [0, 1]). With frame_stack > 1 the keys get a leading time axis, the history padded
    with the first observation at reset, as robomimic's FrameStackWrapper does (dexvil's env stacks the
    images).
    """

    def __init__(self, ckpt_path: str) -> None:
        self.ckpt_path = ckpt_path
        self._policy = None
        self._history: dict[str, deque] | None = None

    def __getstate__(self) -> dict:
        return {"ckpt_path": self.ckpt_path}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["ckpt_path"])

    def _load(self) -> None:
        torch.set_num_threads(1)
        with contextlib.redirect_stdout(io.StringIO()):  # robomimic prints its obs spec on every load
            self._policy, ckpt = FileUtils.policy_from_checkpoint(ckpt_path=self.ckpt_path, device="cpu")
        config = json.loads(ckpt["config"])
        modalities = config["observation"]["modalities"]["obs"]
        (self._image_key,) = modalities["rgb"]
        self._low_dim = list(modalities["low_dim"])
        self._frames = int(config["train"]["frame_stack"])

    def reset(self) -> None:
        if self._policy is None:
            self._load()
        self._policy.start_episode()
        self._history = None

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        rgb = obs["rgb"]
        if len(rgb) != self._frames:
            raise ValueError(f"The env gives {len(rgb)} frames, the checkpoint wants {self._frames}.")
        low_dim = {key: obs[key] for key in self._low_dim}
        if self._frames == 1:
            ob = {self._image_key: rgb[-1], **low_dim}
        else:
            if self._history is None:
                self._history = {key: deque([value] * self._frames, maxlen=self._frames)
                                 for key, value in low_dim.items()}
            else:
                for key, value in low_dim.items():
                    self._history[key].append(value)
            ob = {self._image_key: rgb, **{key: np.stack(values) for key, values in self._history.items()}}
        return self._policy(ObsUtils.process_obs_dict(ob))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--steps", type=int, default=100, help="gradient steps per epoch")
    parser.add_argument("--episodes", type=int, default=100, help="held-out evaluation episodes")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--min-success", type=float, default=0.5, help="fail below this success rate")
    parser.add_argument("--started", type=float, default=time.time(), help="start time (s since the epoch)")
    args = parser.parse_args()
    dataset, out = args.dataset.resolve(), args.out.resolve()

    config = build_config(dataset, out, args.epochs, args.steps)
    config_path = out / "robomimic_bc.json"
    config_path.write_text(json.dumps(config, indent=2) + "\n")
    experiment = out / "robomimic" / EXPERIMENT
    shutil.rmtree(experiment, ignore_errors=True)  # robomimic would ask on stdin before replacing it
    print(f"== training robomimic BC: {args.epochs} epochs × {args.steps} steps, batch "
          f"{config['train']['batch_size']} (log: {out / 'train.log'})", flush=True)
    start = time.time()
    try:
        train(config_path, out / "train.log")
    except RuntimeError as error:
        print(f"FAILED: {error}", file=sys.stderr)
        return 1
    train_minutes = (time.time() - start) / 60
    (ckpt,) = experiment.glob(f"*/models/model_epoch_{args.epochs}.pth")

    with h5py.File(dataset, "r") as file:
        env_args = json.loads(file["data"].attrs["env_args"])
    print(f"== evaluating {ckpt.relative_to(out)} with dexvil: {args.episodes} held-out episodes, "
          f"{args.workers} workers", flush=True)
    summary, _ = evaluate(RobomimicPolicy(str(ckpt)), env_args["task"], episodes=args.episodes,
                          workers=args.workers, camera=env_args["cameras"][0], size=env_args["size"],
                          frames=config["train"]["frame_stack"], touch=env_args["touch"],
                          quality=env_args["quality"], proprio=True)
    low, high = summary.success_ci95
    rows = [("training (robomimic)", f"{train_minutes:.1f} min"), ("epochs", str(args.epochs)),
            ("gradient steps", str(args.epochs * args.steps)), ("held-out episodes", str(summary.episodes)),
            ("success rate (95% CI)", f"{summary.success_rate:.2f} [{low:.2f}, {high:.2f}]"),
            ("total wall time", f"{(time.time() - args.started) / 60:.1f} min")]
    print("\n".join(f"{name:<22} {value}" for name, value in rows))
    if summary.success_rate < args.min_success:
        print(f"FAILED: success rate {summary.success_rate:.2f} < {args.min_success}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
