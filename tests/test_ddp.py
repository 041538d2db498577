"""Data-parallel BC with torch DDP: gloo, 2 CPU processes, against one process with the same global batch."""

import json
import subprocess
import sys

import torch
from ddp_entry import train

from dexvil.cli.commands import main
from dexvil.execution.distributed import launch
from dexvil.networks.policy import load_model

# Float summation order differs between one process of 2 threads and 2 of 1: measured 8e-6 after 9 steps.
SAME_STEP = 1e-4


def _losses(run):
    return [json.loads(line)["train_loss"] for line in (run / "metrics.jsonl").read_text().splitlines()]


def _largest_difference(run, other):
    mine, theirs = load_model(run)[1].state_dict(), load_model(other)[1].state_dict()
    assert mine.keys() == theirs.keys()
    return max((mine[k].float() - theirs[k].float()).abs().max().item() for k in mine)


def _train(dataset, out, epochs, processes=1, resume=False):
    argv = [str(dataset), str(out), str(epochs), *(["resume"] if resume else [])]
    assert (launch(train, argv, processes) if processes > 1 else train(argv)) == 0


def test_two_processes_take_the_single_process_steps(door_dataset, tmp_path):
    """Each rank takes half of each global batch and the gradients are averaged: the same steps as one process."""
    _train(door_dataset, tmp_path / "one", 1)
    _train(door_dataset, tmp_path / "two", 1, processes=2)
    assert _largest_difference(tmp_path / "one", tmp_path / "two") < SAME_STEP
    assert torch.allclose(torch.tensor(_losses(tmp_path / "two")), torch.tensor(_losses(tmp_path / "one")), rtol=1e-5)


def test_resume_across_world_sizes_continues_the_same_run(door_dataset, tmp_path):
    _train(door_dataset, tmp_path / "straight", 2)
    for first, then in ((2, 1), (1, 2)):
        run = tmp_path / f"{first}to{then}"
        _train(door_dataset, run, 1, processes=first)
        _train(door_dataset, run, 2, processes=then, resume=True)
        assert [json.loads(line)["epoch"] for line in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2]
        assert _largest_difference(run, tmp_path / "straight") < SAME_STEP, f"{first} → {then} processes"
        assert torch.allclose(torch.tensor(_losses(run)), torch.tensor(_losses(tmp_path / "straight")), rtol=1e-5)


def test_the_paper_network_trains_under_ddp_from_the_cli(door_dataset, tmp_path):
    """With batch-norm each rank normalises its half batch: not the single-process step, but it trains."""
    out = tmp_path / "bn"
    assert main(["train", "--dataset", str(door_dataset), "--out", str(out), "--batch-size", "64", "--epochs", "2",
                 "--lr", "1e-3", "--ddp", "2"]) == 0
    losses = _losses(out)
    assert len(losses) == 2 and losses[1] < losses[0]
    assert load_model(out)[1].config.batch_norm


def test_a_failing_rank_is_one_sentence(door_dataset, tmp_path, capsys):
    # The window is checked against the episodes inside each training process, after the launch.
    assert main(["train", "--dataset", str(door_dataset), "--out", str(tmp_path / "run"), "--window", "100000",
                 "--epochs", "1", "--ddp", "2"]) == 2
    assert "A DDP training process failed" in capsys.readouterr().err


def test_a_missing_dataset_is_refused_before_any_process_starts(tmp_path, capsys):
    assert main(["train", "--dataset", str(tmp_path / "missing.hdf5"), "--out", str(tmp_path / "run"),
                 "--epochs", "1", "--ddp", "2"]) == 2
    assert f"No dataset at {tmp_path / 'missing.hdf5'}." in capsys.readouterr().err


def test_global_batch_must_split_evenly(door_dataset, tmp_path, capsys):
    assert main(["train", "--dataset", str(door_dataset), "--out", str(tmp_path / "odd"), "--batch-size", "63",
                 "--epochs", "1", "--ddp", "2"]) == 2
    assert "must be a multiple of the 2 DDP processes" in capsys.readouterr().err


def test_torchrun_runs_dexvil_train_as_a_group_and_rank_0_alone_reports(door_dataset, tmp_path):
    out = tmp_path / "torchrun"
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
               "-m", "dexvil", "train", "bc", "--dataset", str(door_dataset), "--out", str(out), "--epochs", "2",
               "--batch-size", "64", "--eval-episodes", "0"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.count(f"{out}: 2 epochs") == 1, done.stdout
    assert [json.loads(line)["epoch"] for line in (out / "metrics.jsonl").read_text().splitlines()] == [1, 2]
    assert load_model(out)[1].config.batch_norm
