"""Data-parallel BC with torch DDP: gloo, 2 CPU processes, against one process with the same global batch."""

import json

import pytest

from dexvil.cli import main


def _losses(run):
    return [json.loads(line)["train_loss"] for line in (run / "metrics.jsonl").read_text().splitlines()]


def _train(dataset, out, *extra):
    return main(["train", "--dataset", str(dataset), "--out", str(out), "--batch-size", "64", "--lr", "1e-3",
                 "--seed", "3", *extra])


def test_two_processes_follow_the_single_process_loss_curve(door_dataset, tmp_path):
    assert _train(door_dataset, tmp_path / "one", "--epochs", "3") == 0
    assert _train(door_dataset, tmp_path / "two", "--epochs", "3", "--ddp", "2") == 0
    one, two = _losses(tmp_path / "one"), _losses(tmp_path / "two")
    assert len(two) == 3 and two[-1] < two[0]
    # Same batches and gradients up to batch-norm statistics, computed per process on half the batch.
    assert two == pytest.approx(one, rel=0.15, abs=0.1)
    assert (tmp_path / "two" / "checkpoint" / "model.safetensors").is_file()


def test_resume_across_world_sizes(door_dataset, tmp_path):
    out = tmp_path / "run"
    assert _train(door_dataset, out, "--epochs", "1", "--ddp", "2") == 0
    assert _train(door_dataset, out, "--epochs", "2", "--resume") == 0
    assert [json.loads(line)["epoch"] for line in (out / "metrics.jsonl").read_text().splitlines()] == [1, 2]


def test_global_batch_must_split_evenly(door_dataset, tmp_path, capsys):
    assert main(["train", "--dataset", str(door_dataset), "--out", str(tmp_path / "odd"), "--batch-size", "63",
                 "--epochs", "1", "--ddp", "2"]) == 2
    assert "must be a multiple of the 2 DDP processes" in capsys.readouterr().err
