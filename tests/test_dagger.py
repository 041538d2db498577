"""DAgger: β schedules, mixture rollouts labelled by the expert, aggregation, per-round retraining, resume."""

import json
import shutil
import signal
import subprocess
import sys
from dataclasses import replace

import h5py
import numpy as np
import pytest
from conftest import wait_for_line
from tensorboard_events import tensorboard_scalars

from dexvil.algos.bc import TrainConfig, train_bc
from dexvil.algos.beta import BetaSchedule
from dexvil.algos.dagger import DaggerConfig, run_dagger
from dexvil.cli.commands import main
from dexvil.data.metrics import read_rounds
from dexvil.experts import load_expert
from dexvil.networks.policy import read_run_config

TINY = DaggerConfig(task="door", rounds=3, episodes_per_round=2, epochs_per_round=1, size=32,
                    schedule=BetaSchedule(decay=0.5))
TRAIN = TrainConfig(batch_size=64, tensorboard=True, eval_episodes=1, eval_workers=2)


def test_beta_schedules():
    exponential = BetaSchedule()  # the authors': β0 = 1, decay 0.2
    assert [exponential.beta(k) for k in range(4)] == pytest.approx([1.0, 0.2, 0.04, 0.0])  # 0.008 < cutoff
    linear = BetaSchedule(beta0=0.9, decay=0.3, kind="linear")
    assert [linear.beta(k) for k in range(5)] == pytest.approx([0.9, 0.6, 0.3, 0.0, 0.0])
    with pytest.raises(ValueError, match="Unknown β schedule 'cosine'"):
        BetaSchedule(kind="cosine")


@pytest.fixture(scope="module")
def dagger_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("dagger") / "run"
    history = run_dagger(config=TINY, out=out, train=TRAIN, progress=False)
    return out, history


def test_rounds_aggregate_mixture_data_labelled_by_the_expert(dagger_run):
    out, history = dagger_run
    assert [r.round for r in history] == [0, 1, 2]
    assert [r.beta for r in history] == [1.0, 0.5, 0.25]
    assert [r.trajectories for r in history] == [2, 4, 6] and [r.epochs for r in history] == [1, 2, 3]
    assert all(r.success_rate is not None for r in history)
    expert = load_expert("door")
    with h5py.File(out / "data.hdf5") as file:
        demos = [file[f"data/demo_{i}"] for i in range(6)]
        assert [int(d.attrs["seed"]) for d in demos] == [0, 1, 2, 3, 4, 5]
        assert [d.attrs["beta"] for d in demos] == [1.0, 1.0, 0.5, 0.5, 0.25, 0.25]
        assert demos[4].attrs["source"] == "dagger round 2"
        mixed = demos[4]
        np.testing.assert_allclose(mixed["actions"][()], expert.act(mixed["obs/state"][()]), rtol=1e-5, atol=1e-5)
        executed_by_student = ~np.all(np.isclose(mixed["actions"][()], mixed["executed_actions"][()]), axis=1)
        assert 0.5 < executed_by_student.mean() < 0.95, "β = 0.25: the student acts on about 3 steps in 4"
        assert np.array_equal(demos[0]["actions"][()], demos[0]["executed_actions"][()])
    lines = (out / "dagger.jsonl").read_text().splitlines()
    assert [json.loads(line)["round"] for line in lines] == [0, 1, 2]
    rounds = tensorboard_scalars(out, "dagger/success_rate")
    assert rounds == [(r.trajectories, pytest.approx(r.success_rate)) for r in history]
    # One BC epoch per round, each logged at its samples (batch 64 × gradient steps so far).
    assert [step for step, _ in tensorboard_scalars(out, "epoch")] == [64 * r.steps for r in history]
    assert main(["plot", str(out)]) == 0
    assert (out / "dagger_curve.png").stat().st_size > 1000 and (out / "learning_curve.png").is_file()


def test_rerun_resumes_after_the_last_finished_round(dagger_run, tmp_path):
    out, history = shutil.copytree(dagger_run[0], tmp_path / "run"), dagger_run[1]  # the module's run stays as it is
    before = (out / "dagger.jsonl").read_text()
    with h5py.File(out / "data.hdf5") as file:
        first_frames = file["data/demo_3/obs/vil_camera_image"][()]
    more = run_dagger(config=DaggerConfig(**{**vars(TINY), "rounds": 4}), out=out, train=TRAIN, progress=False)
    assert [r.round for r in more] == [0, 1, 2, 3] and more[:3] == history
    assert (out / "dagger.jsonl").read_text().startswith(before)
    assert read_run_config(out).algo_config["rounds"] == 4, "config.json says how many rounds the run has"
    with h5py.File(out / "data.hdf5") as file:
        assert len(file["data"]) == 8 and file["data/demo_7"].attrs["beta"] == pytest.approx(0.125)
        assert np.array_equal(file["data/demo_3/obs/vil_camera_image"][()], first_frames)


def test_a_resumed_run_refuses_other_data_settings_and_keeps_its_rounds(dagger_run, tmp_path, capsys):
    out = shutil.copytree(dagger_run[0], tmp_path / "run")
    before = (out / "dagger.jsonl").read_text()
    argv = ["train", "dagger", "--config", str(out / "config.json"), "--rounds", "4", "--episodes-per-round", "3",
            "--out", str(out)]
    assert main(argv) == 2
    assert (f"{out} holds a DAgger run with episodes_per_round 2, not 3: resume it with its own settings "
            f"(`--config {out / 'config.json'}`; only --rounds, --eval-episodes, --eval-seed, --workers may change), "
            "or choose another --out.") in capsys.readouterr().err
    assert (out / "dagger.jsonl").read_text() == before
    with h5py.File(out / "data.hdf5") as file:
        assert len(file["data"]) == 6, "no episode was rolled out"


def test_config_continues_a_run_whose_collection_and_training_seeds_differ(tmp_path):
    # reproduce's runs: rollouts from episode seed 1000·k, training seed k, each its own flag; `--config` keeps
    # both, so the run continues instead of being refused as another run.
    out = tmp_path / "run"
    run_dagger(config=replace(TINY, rounds=1, episode_seed=1000), out=out,
               train=replace(TRAIN, seed=1, tensorboard=False), progress=False)
    assert main(["train", "dagger", "--config", str(out), "--rounds", "2", "--out", str(out)]) == 0
    stored = read_run_config(out)
    assert (stored.algo_config["episode_seed"], stored.train["seed"], stored.algo_config["rounds"]) == (1000, 1, 2)
    with h5py.File(out / "data.hdf5") as file:
        assert [file[f"data/demo_{i}"].attrs["seed"] for i in range(4)] == [1000, 1001, 1002, 1003]
    assert main(["train", "dagger", "--config", str(out), "--seed", "5", "--episode-seed", "7", "--out",
                 str(tmp_path / "other"), "--rounds", "1"]) == 0
    other = read_run_config(tmp_path / "other")
    assert (other.algo_config["episode_seed"], other.train["seed"]) == (7, 5), "each flag sets its own part"


def test_the_cosine_schedule_decays_to_zero_within_each_round(tmp_path):
    config = replace(TINY, rounds=2, epochs_per_round=2)
    history = run_dagger(config=config, out=tmp_path / "run", train=replace(TRAIN, lr=1e-3, lr_schedule="cosine"),
                         progress=False)
    assert [record.epochs for record in history] == [2, 4]
    lrs = [json.loads(line)["lr"] for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    # each epoch's last step: half-way down, near 0 at the round's end, then up again for the next round
    assert 4e-4 < lrs[0] < 7e-4 and lrs[1] < 5e-5 and 4e-4 < lrs[2] < 7e-4 and lrs[3] < 5e-5, lrs


def test_init_dataset_is_round_zero(door_dataset, tmp_path, capsys):
    out = tmp_path / "from_bc"
    assert main(["train", "dagger", "--task", "door", "--init-dataset", str(door_dataset), "--out", str(out),
                 "--rounds", "2", "--episodes-per-round", "1", "--epochs-per-round", "1", "--batch-size", "64",
                 "--eval-episodes", "1", "--workers", "1", "--camera", "fixed"]) == 0
    assert "2 rounds, 4 trajectories" in capsys.readouterr().out
    assert read_run_config(out).env.camera == "fixed", "the student learns from, and rolls out with, --camera"
    with h5py.File(out / "data.hdf5") as file:
        added = file["data/demo_3"]
        assert added.attrs["seed"] == 3 and added.attrs["beta"] == pytest.approx(0.2)
        assert added["obs/fixed_image"].shape == (200, 32, 32, 3), "new rounds record every camera of the dataset"
    assert main(["train", "dagger", "--task", "door", "--init-dataset", str(door_dataset), "--camera",
                 "close", "--out", str(tmp_path / "other")]) == 2
    assert "The dataset has no 'close' images: it holds vil_camera, fixed" in capsys.readouterr().err
    assert main(["train", "dagger", "--out", str(out)]) == 2
    assert "dexvil train dagger: --task is required" in capsys.readouterr().err


def test_init_checkpoint_is_round_zeros_student(door_dataset, tmp_path):
    bc_run = tmp_path / "bc"
    train_bc(dataset=door_dataset, out=bc_run, config=TrainConfig(epochs=1, batch_size=64), progress=False)
    out = tmp_path / "dagger"
    config = DaggerConfig(task="door", rounds=2, episodes_per_round=1, epochs_per_round=1,
                          init_dataset=str(door_dataset), init_checkpoint=str(bc_run))
    history = run_dagger(config=config, out=out, train=replace(TRAIN, eval_workers=1), progress=False)
    assert [(r.round, r.epochs, r.trajectories) for r in history] == [(0, 1, 3), (1, 2, 4)]
    assert history[0].next_episode == 3 and history[1].next_episode == 4
    assert history[0].success_rate is not None, "round 0 evaluates the adopted student"
    stored = read_run_config(out)
    assert (stored.algo, stored.algo_config["init_checkpoint"]) == ("dagger", str(bc_run)), "not the BC run's config"
    assert (bc_run / "checkpoint" / "model.safetensors").is_file(), "the BC run itself is left as it was"
    with pytest.raises(ValueError, match="needs --init-dataset"):
        run_dagger(config=replace(config, init_dataset=None), out=tmp_path / "other", progress=False)


def test_a_run_killed_during_a_rounds_rollouts_resumes_that_round(dagger_run, tmp_path):
    """What kill -9 during round 2's rollouts leaves: round 1 recorded, episode 4 of round 2 written, 5 not."""
    out, history = shutil.copytree(dagger_run[0], tmp_path / "run"), dagger_run[1]
    lines = (out / "dagger.jsonl").read_text().splitlines(keepends=True)
    (out / "dagger.jsonl").write_text("".join(lines[:2]))
    with h5py.File(out / "data.hdf5", "a") as file:
        del file["data/demo_5"]
        kept_frames = file["data/demo_4/obs/vil_camera_image"][()]
    resumed = run_dagger(config=TINY, out=out, train=TRAIN, progress=False)
    assert resumed[:2] == history[:2] and resumed[2].round == 2 and resumed[2].trajectories == 6
    with h5py.File(out / "data.hdf5") as file:
        assert sorted(file["data"]) == [f"demo_{i}" for i in range(6)]
        assert np.array_equal(file["data/demo_4/obs/vil_camera_image"][()], kept_frames), "episode 4 is kept"
        redone = file["data/demo_5"]
        assert redone.attrs["seed"] == 5 and redone.attrs["beta"] == pytest.approx(0.25)
        assert int(file["data"].attrs["total"]) == 6 * 200


def test_ctrl_c_during_dagger_says_how_to_resume_and_the_rerun_finishes(tmp_path, start_cli):
    out = tmp_path / "interrupted"
    argv = [sys.executable, "-m", "dexvil", "train", "dagger", "--task", "door", "--rounds", "2",
            "--episodes-per-round", "2", "--epochs-per-round", "1", "--size", "32", "--workers", "2",
            "--eval-episodes", "1", "--batch-size", "64", "--out", str(out)]
    process, lines, reader = start_cli(argv)
    wait_for_line(process, lines, "round 1 rollouts", timeout=400)  # round 0 is finished
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=120) == 130, "".join(lines)
    reader.join(timeout=10)
    assert f"dexvil: interrupted in round 1: the finished rounds, that round's finished episodes and its last " \
           f"checkpoint are in {out}; rerun the same command to resume." in "".join(lines)
    assert [r.round for r in read_rounds(out)] == [0]
    rerun = subprocess.run(argv, capture_output=True, check=False, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    assert [r.trajectories for r in read_rounds(out)] == [2, 4]
