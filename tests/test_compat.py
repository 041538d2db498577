"""Files written before the redesign (registries, composed run config) still load: run folders and results."""

import json
import shutil
from pathlib import Path

import pytest
import torch

from dexvil.algos import algorithm_options, trainer_options
from dexvil.cli.commands import main
from dexvil.core.config import ModelConfig, read_run_config
from dexvil.experiments.plan import read_results
from dexvil.experiments.plots import plot_reproduction
from dexvil.experiments.summary import write_summary
from dexvil.networks.models import VisuomotorPolicy
from dexvil.networks.policy import load_model, save_checkpoint

DOCS_RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"

# config.json as dexvil wrote it before config.json had an algo part: a visual-RL run named itself in
# `train`, the model had no `type`, and the spatial-softmax encoder's keypoints were a model field.
OLD_MODEL = {"image_size": 32, "proprio_dim": 27, "touch_dim": 21, "action_dim": 28, "frames": 3, "fusion": "late",
             "use_proprio": True, "use_touch": True, "channels": [16, 32, 32, 32], "batch_norm": True,
             "feature_dim": 200, "hidden_dim": 128, "dropout": 0.0, "loss": "nll", "encoder": "spatial-softmax",
             "keypoints": 8}
OLD_CONFIG = {"format": "dexvil-run-v1", "model": OLD_MODEL,
              "env": {"task": "door", "camera": "vil_camera", "size": 32, "frames": 3, "touch": "binary",
                      "proprio": True, "quality": "fast", "horizon": None},
              "dataset_env_args": {}, "train": {"algo": "visual-rl", "timesteps": 64, "envs": 1, "seed": 0}}


def test_an_old_run_folder_loads_with_its_weights(tmp_path):
    torch.manual_seed(0)
    old = VisuomotorPolicy(ModelConfig(**{**{k: v for k, v in OLD_MODEL.items() if k != "keypoints"},
                                          "channels": (16, 32, 32, 32), "encoder_options": {"keypoints": 8}}))
    run = tmp_path / "old_run"
    save_checkpoint(run, old, None, {"epoch": 1, "step": 2, "train_seconds": 0.0})
    (run / "config.json").write_text(json.dumps(OLD_CONFIG))
    config = read_run_config(run)
    assert config.algo == "visual-rl" and "algo" not in config.train and config.train["timesteps"] == 64
    assert config.model.encoder_options == {"keypoints": 8}
    _, model = load_model(run)
    for name, value in old.state_dict().items():
        assert torch.equal(model.state_dict()[name], value), name
    assert model.encoder[-1].to_keypoints.out_channels == 8


def test_a_flatten_run_of_the_old_format_drops_its_unused_keypoints(tmp_path):
    run = tmp_path / "bc"
    model = {**OLD_MODEL, "encoder": "flatten", "keypoints": 32, "dropout": 0.2}
    run.mkdir()
    (run / "config.json").write_text(json.dumps({**OLD_CONFIG, "model": model, "train": {"epochs": 3}}))
    config = read_run_config(run)
    assert config.algo == "bc" and config.model.encoder_options == {} and config.options().encoder == "flatten"


def test_a_diffusion_run_stored_before_its_objective_was_an_option_still_predicts_the_noise():
    from dexvil.core.config import read_run_config

    run = Path(__file__).parents[1] / "docs" / "results" / "few-demo-study" / "chi"  # stored by the code before
    assert "prediction" not in json.loads((run / "config.json").read_text())["model"]
    assert read_run_config(run).model.prediction == "epsilon"
    assert read_run_config(run.parent / "sample").model.prediction == "sample"


def test_every_committed_result_file_loads_and_plots(tmp_path):
    for root, budget in ((DOCS_RESULTS, "cpu"), (DOCS_RESULTS / "cpu-long", "cpu-long")):
        results = read_results(root)
        assert len(results) >= 12 and all(0.0 <= r["success_rate"] <= 1.0 for r in results)
        assert {r["budget"] for r in results} == {budget}, "a sweep inside another's folder is not part of it"
    copy = shutil.copytree(DOCS_RESULTS, tmp_path / "results")
    for root in (copy, copy / "cpu-long"):
        assert root / "summary.md" in plot_reproduction(root)


@pytest.mark.parametrize("sweep", ["cpu-long", "final"])
def test_the_experiments_page_summary_is_the_one_the_committed_results_give(sweep, tmp_path):
    summary = write_summary(read_results(DOCS_RESULTS / sweep), tmp_path / "summary.md").read_text()
    assert summary == (DOCS_RESULTS / sweep / "summary.md").read_text(), f"dexvil plot docs/results/{sweep}"
    blocks = [block for block in summary.split("\n\n") if block.startswith(("|", "- "))]  # the table, the claims
    page = (DOCS_RESULTS.parent / "experiments.md").read_text()
    assert len(blocks) == 2 and all(block.strip() in page for block in blocks), \
        f"copy docs/results/{sweep}/summary.md's table and claims into docs/experiments.md"


def test_config_of_an_old_bc_run_gives_its_settings_and_asks_for_the_dataset_it_did_not_record(door_dataset, tmp_path,
                                                                                               capsys):
    old = tmp_path / "old"
    old.mkdir()
    model = {**OLD_MODEL, "encoder": "flatten", "keypoints": 32}
    train = {"epochs": 1, "batch_size": 32, "lr": 0.001, "seed": 5, "eval_episodes": 0}
    (old / "config.json").write_text(json.dumps({**OLD_CONFIG, "model": model, "train": train}))
    assert main(["train", "--config", str(old), "--out", str(tmp_path / "x")]) == 2
    assert "--dataset is required (or give --config" in capsys.readouterr().err
    again = tmp_path / "again"
    assert main(["train", "--config", str(old / "config.json"), "--dataset", str(door_dataset), "--out", str(again),
                 "--workers", "1"]) == 0
    stored = json.loads((again / "config.json").read_text())
    assert stored["algo"] == {"name": "bc", "dataset": str(door_dataset)}
    assert {key: stored["train"][key] for key in train} == train


def test_a_dagger_run_from_before_its_evaluation_was_the_trainers_keeps_its_settings(tmp_path):
    """DAgger's options once held the rollouts' seed as `seed`, repeated the trainer's workers and evaluation, and
    named the student's camera again."""
    run = tmp_path / "dagger"
    run.mkdir()
    algo = {"name": "dagger", "task": "door", "rounds": 2, "episodes_per_round": 2, "seed": 1000, "workers": 2,
            "eval_episodes": 10, "eval_seed": 10000, "camera": "vil_camera"}
    train = {"epochs": 3, "seed": 1, "eval_episodes": 10, "eval_seed": 10000, "eval_workers": 2}
    (run / "config.json").write_text(json.dumps({**OLD_CONFIG, "algo": algo, "train": train}))
    config = read_run_config(run)
    options = algorithm_options(config)
    assert (options.episode_seed, options.rounds, trainer_options(config).eval_episodes) == (1000, 2, 10)
