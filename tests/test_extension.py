"""Extending dexvil from outside the package: a toy algorithm with its own model type, a toy encoder, a toy
policy class, a toy task and a toy export format.

Each plugs in with one registration line, then trains, saves, loads and evaluates through dexvil's own
paths (the CLI's generated `train` subcommand, config.json, the checkpoint loader, parallel evaluation).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
import torch
from torch import nn

from dexvil.algos import TrainResult, algorithm_options, register_algorithm
from dexvil.cli.commands import main
from dexvil.core.config import ObservationConfig, register_model, write_run_config
from dexvil.core.encoders import register_encoder
from dexvil.core.tasks import TASKS
from dexvil.data.hdf5 import completed_demos, open_hdf5
from dexvil.export import register_exporter
from dexvil.networks.models import FrameStudent
from dexvil.networks.policy import load_model, save_checkpoint
from dexvil.sim.registration import register_task


# ------------------------------------------------------------- a toy algorithm and model type
@dataclass(frozen=True)
class MeanActionModelConfig:
    type: ClassVar[str] = "mean-action"
    action_dim: int

    def as_dict(self) -> dict:
        return {"action_dim": self.action_dim}

    @classmethod
    def from_dict(cls, values: dict) -> MeanActionModelConfig:
        return cls(**values)


class MeanActionPolicy(nn.Module):
    """Always the dataset's mean action."""

    def __init__(self, config: MeanActionModelConfig) -> None:
        super().__init__()
        self.config = config
        self.register_buffer("action", torch.zeros(config.action_dim))

    def forward(self, rgb: torch.Tensor, proprio: Any = None, touch: Any = None, stacks: Any = None) -> torch.Tensor:
        return self.action.expand(len(rgb), -1)

    def unnormalise_action(self, action: torch.Tensor) -> torch.Tensor:
        return action


@dataclass(frozen=True)
class MeanActionOptions:
    dataset: str
    """HDF5 dataset whose mean action the policy plays"""
    scale: float = 1.0
    """multiply the mean action by this"""


def train_mean_action(run, out: Path, *, resume: bool = False, progress: bool = True) -> TrainResult:
    options = algorithm_options(run)
    with open_hdf5(Path(options.dataset)) as file:
        actions = np.concatenate([file[f"data/{demo}/actions"][()] for demo in completed_demos(file)])
    model = MeanActionPolicy(MeanActionModelConfig(action_dim=actions.shape[1]))
    model.action.copy_(torch.as_tensor(actions.mean(axis=0) * options.scale))
    write_run_config(out, replace(run, model=model.config))
    save_checkpoint(out, model, None, {"epoch": 1, "step": 0, "train_seconds": 0.0})
    return TrainResult(run=out, epochs=1, steps=0, train_loss=None, valid_loss=None, success_rate=None,
                       success_ci95=None, eval_episodes=0, train_seconds=0.0)


register_model("mean-action", MeanActionModelConfig, MeanActionPolicy)
register_algorithm("mean-action", MeanActionOptions, train_mean_action, summary="the dataset's mean action")


# --------------------------------------------------------------------------------- a toy encoder
@dataclass(frozen=True)
class AveragePoolOptions:
    width: int = 4
    """average-pool: output channels of its one convolution"""


def average_pool_encoder(in_channels: int, image_size: int, channels: tuple[int, ...], batch_norm: bool,
                         options: AveragePoolOptions) -> nn.Module:
    return nn.Sequential(nn.Conv2d(in_channels, options.width, 3, padding=1), nn.ReLU(), nn.AdaptiveAvgPool2d(2))


register_encoder("average-pool", average_pool_encoder, AveragePoolOptions, summary="one convolution, pooled 2×2")


# ---------------------------------------------------------------------------------- a toy policy class
@dataclass(frozen=True)
class LinearChunkOptions:
    horizon: int = 2
    """diffusion, act: actions per predicted chunk (the dataset pads chunks at an episode's end)"""
    action_steps: int = 2
    """diffusion, act: actions executed from each chunk before the next is predicted (receding horizon;
    default: half the horizon)"""
    hidden: int = 8
    """linear-chunk: width of its one hidden layer"""


@dataclass(frozen=True)
class LinearChunkConfig(LinearChunkOptions, ObservationConfig):
    type: ClassVar[str] = "linear-chunk"


class LinearChunkPolicy(FrameStudent):
    """A chunk of actions from the fused features by a two-layer MLP, trained by MSE."""

    def __init__(self, config: LinearChunkConfig) -> None:
        super().__init__(config)
        self.mlp = nn.Sequential(nn.Linear(self.fused_dim, config.hidden), nn.ReLU(),
                                 nn.Linear(config.hidden, config.horizon * config.action_dim))

    def _chunks(self, encoded, proprio, touch):
        return self.mlp(self.fuse_encoded(encoded, proprio, touch)).reshape(len(encoded), self.horizon, -1)

    def training_loss(self, batch):
        chunks = self._chunks(self.encode(batch["frames"], batch["stacks"]), batch["proprio"], batch.get("touch"))
        return (chunks - self.normalise_action(self.action_chunks(batch))).pow(2).mean()

    def actions(self, encoded, proprio, touch):
        return self.unnormalise_action(self._chunks(encoded, proprio, touch))


register_model("linear-chunk", LinearChunkConfig, LinearChunkPolicy, LinearChunkOptions,
               summary="a two-layer MLP's chunk of actions")


# ----------------------------------------------------------------------------------------- tests
def test_a_toy_algorithm_trains_saves_loads_and_evaluates_through_the_cli(door_dataset, tmp_path, capsys):
    run = tmp_path / "mean"
    assert main(["train", "mean-action", "--dataset", str(door_dataset), "--out", str(run), "--scale", "0.5"]) == 0
    stored = json.loads((run / "config.json").read_text())
    assert stored["algo"] == {"name": "mean-action", "dataset": str(door_dataset), "scale": 0.5}
    assert stored["model"]["type"] == "mean-action"
    config, model = load_model(run)
    assert isinstance(model, MeanActionPolicy) and config.env.task == "door"
    with open_hdf5(door_dataset) as file:
        mean = np.concatenate([file[f"data/{d}/actions"][()] for d in completed_demos(file)]).mean(axis=0)
    np.testing.assert_allclose(model.action.numpy(), 0.5 * mean, rtol=1e-6)
    capsys.readouterr()
    # Two workers: each unpickles the policy in a fresh process, which imports this module to know the type.
    assert main(["eval", str(run), "--episodes", "2", "--workers", "2", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["episodes"] == 2 and 0.0 <= report["success_rate"] <= 1.0


def test_the_generated_cli_lists_a_registered_algorithm_with_its_own_flags(capsys):
    with pytest.raises(SystemExit):
        main(["train", "mean-action", "--help"])
    text = capsys.readouterr().out
    assert "--scale SCALE" in text and "multiply the mean action by this (default: 1.0)" in text
    assert "--epochs" in text, "the trainer part is the default TrainConfig"


def test_a_toy_encoder_trains_with_bc_and_its_run_reloads(door_dataset, tmp_path):
    run = tmp_path / "bc"
    assert main(["train", "bc", "--dataset", str(door_dataset), "--out", str(run), "--encoder", "average-pool",
                 "--width", "3", "--epochs", "1", "--batch-size", "32", "--eval-episodes", "1", "--workers", "2"]) == 0
    config, model = load_model(run)
    assert config.model.encoder == "average-pool" and config.model.encoder_options == {"width": 3}
    assert model.encoder[0].out_channels == 3
    assert model.features[2].in_features == 3 * 2 * 2 * 3, "3 frames × 3 channels × 2×2 pooled"
    metrics = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert metrics[-1]["eval_episodes"] == 1


def test_an_encoder_option_given_to_another_encoder_is_refused(door_dataset, tmp_path, capsys):
    assert main(["train", "bc", "--dataset", str(door_dataset), "--out", str(tmp_path / "r"), "--width", "3"]) == 2
    assert "--width is not an option of the flatten encoder" in capsys.readouterr().err


# ----------------------------------------------------------------------- a task from outside
def test_a_toy_policy_class_trains_resumes_and_evaluates_with_workers(door_dataset, tmp_path, capsys):
    run = tmp_path / "chunk"
    common = ["train", "bc", "--dataset", str(door_dataset), "--out", str(run), "--policy", "linear-chunk",
              "--hidden", "6", "--horizon", "4", "--batch-size", "32", "--workers", "2", "--eval-episodes", "1"]
    assert main([*common, "--epochs", "1"]) == 0
    assert main([*common, "--epochs", "2", "--resume"]) == 0
    config, model = load_model(run)
    assert isinstance(model, LinearChunkPolicy) and (config.model.hidden, model.horizon) == (6, 4)
    assert [json.loads(line)["epoch"] for line in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2]
    capsys.readouterr()
    assert main(["eval", str(run), "--episodes", "2", "--workers", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 2
    assert main(["train", "bc", "--dataset", str(door_dataset), "--out", str(tmp_path / "x"), "--hidden", "6"]) == 2
    assert "--hidden is not an option of the visuomotor policy" in capsys.readouterr().err


def test_a_task_registered_outside_the_package_collects_trains_evaluates_and_exports(tmp_path, monkeypatch, request,
                                                                                     session_cache, capsys):
    """tests/toy_task.py registers `door-quick`; worker processes import it through $DEXVIL_PLUGINS."""
    pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    monkeypatch.setenv("DEXVIL_PLUGINS", "toy_task")
    import toy_task  # noqa: F401  (this process registers it as a user's script would)

    request.addfinalizer(lambda: (TASKS.pop("door-quick"), sys.modules.pop("toy_task")))  # the four tasks again

    data, run, export = tmp_path / "quick.hdf5", tmp_path / "bc", tmp_path / "lerobot"
    assert main(["collect", "--task", "door-quick", "--episodes", "2", "--size", "32", "--workers", "2",
                 "--out", str(data)]) == 0
    with open_hdf5(data) as file:
        assert [file[f"data/{demo}/actions"].shape[0] for demo in completed_demos(file)] == [60, 60], "its horizon"
    assert main(["train", "bc", "--dataset", str(data), "--out", str(run), "--epochs", "1", "--batch-size", "32",
                 "--window", "8", "--eval-episodes", "1", "--workers", "2"]) == 0
    capsys.readouterr()
    assert main(["eval", str(run), "--episodes", "2", "--workers", "2", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["task"] == "door-quick" and [e["length"] for e in report["per_episode"]] == [60, 60]
    assert main(["dataset", "export", str(data), "--format", "lerobot", "--out", str(export)]) == 0
    tasks = pq.read_table(export / "meta" / "tasks.parquet").to_pylist()
    assert tasks == [{"task": "Open the door within 60 steps.", "task_index": 0}]


# ------------------------------------------------------------- a toy export format
@dataclass(frozen=True)
class ActionsExport:
    path: Path
    episodes: int

    def describe(self) -> str:
        return f"{self.path}: the actions of {self.episodes} episodes"


def export_actions(dataset: Path, out: Path, cameras: tuple[str, ...] | None, progress: bool) -> ActionsExport:
    """Every finished episode's actions, one array per episode, in an .npz file."""
    with open_hdf5(dataset) as file:
        demos = completed_demos(file)
        np.savez(out, **{demo: file[f"data/{demo}/actions"][()] for demo in demos})
    return ActionsExport(out, len(demos))


register_exporter("actions-npz", export_actions, summary="each episode's actions in an .npz file")


def test_an_export_format_registered_outside_the_package_is_a_format_of_the_command(door_dataset, tmp_path, capsys):
    out = tmp_path / "actions.npz"
    assert main(["dataset", "export", str(door_dataset), "--format", "actions-npz", "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"{out}: the actions of 3 episodes"
    with open_hdf5(door_dataset) as file, np.load(out) as written:
        assert sorted(written) == sorted(completed_demos(file))
        assert all(np.array_equal(written[demo], file[f"data/{demo}/actions"][()]) for demo in written)
    with pytest.raises(SystemExit):
        main(["dataset", "export", str(door_dataset), "--format", "nope", "--out", str(tmp_path / "x")])
    error = capsys.readouterr().err
    assert "argument --format: invalid choice: 'nope'" in error and "actions-npz" in error


def test_a_task_name_is_registered_once():
    with pytest.raises(ValueError, match="A task named 'door' is already registered: choose another name."):
        register_task(TASKS["door"])
