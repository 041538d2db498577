"""The visual RL baseline: PPO on the student's network, exported as a `VisuomotorPolicy` run."""

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading

import numpy as np
import pytest
import torch
from conftest import wait_for_line

pytest.importorskip("stable_baselines3")

from tensorboard_events import tensorboard_images, tensorboard_scalars

from dexvil.algos.visual_rl import RLConfig, _vec_env, close_vec_env, export_student, train_visual_rl
from dexvil.cli.commands import main
from dexvil.core.config import EnvConfig
from dexvil.networks.policy import StudentPolicy, load_model, read_run_config

TINY = RLConfig(timesteps=64, envs=1, n_steps=32, batch_size=32, n_epochs=1)


@pytest.fixture(scope="module")
def rl_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rl") / "ppo"
    config = RLConfig(**{**vars(TINY), "tensorboard": True, "eval_episodes": 1})
    result = train_visual_rl(task="door", out=out, size=32, config=config, progress=False)
    return out, result


def test_ppo_trains_the_students_network_and_writes_a_run(rl_run):
    out, result = rl_run
    assert result.epochs == 2 and result.steps == 2
    lines = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [m["timesteps"] for m in lines] == [32, 64]
    assert [step for step, _ in tensorboard_scalars(out, "train_loss")] == [32, 64], "against environment steps"
    assert [step for step, _ in tensorboard_images(out, "eval_video")] == [64], "the final evaluation's episode"
    assert all(np.isfinite(m["train_loss"]) and m["wall_seconds"] >= m["train_seconds"] for m in lines)
    config = read_run_config(out)
    assert config.algo == "visual-rl" and config.env.camera == "vil_camera" and config.model.dropout == 0
    _, model = load_model(out)
    assert model.features[2].in_features == 3 * 32 * 4 * 4, "the paper's network, as for BC"


def test_exported_student_acts_like_ppos_deterministic_policy(tmp_path, monkeypatch):
    from dexvil.algos import compose
    from dexvil.algos.bc import PolicyOptions
    from dexvil.algos.visual_rl import VisualRLConfig, _ppo, _ppo_student, _vec_env

    run_config = _ppo_student(compose("visual-rl", VisualRLConfig(task="door", size=32), PolicyOptions(), TINY))
    venv = _vec_env(run_config.env, TINY)
    ppo = _ppo(venv, run_config.model, TINY, torch.device("cpu"))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    ppo.learn(32)  # moves weights and the proprio statistics away from their initial values
    assert not list(tmp_path.iterdir()), "SB3's logger leaves no folder in the temporary directory"
    raw = venv.get_original_obs()
    expected, _ = ppo.predict(venv.normalize_obs(raw), deterministic=True)
    student = StudentPolicy(export_student(ppo, venv, run_config.model))
    actual = student.act_batch(raw)
    assert np.abs(venv.obs_rms["proprio"].mean).max() > 0
    np.testing.assert_allclose(np.clip(actual, -1, 1), expected, atol=1e-4)
    venv.close()


def test_resume_continues_from_the_checkpoint(rl_run, tmp_path):
    out, _ = rl_run
    copy = tmp_path / "ppo"
    import shutil

    shutil.copytree(out, copy)
    result = train_visual_rl(task="door", out=copy, size=32, config=RLConfig(**{**vars(TINY), "timesteps": 96}),
                             resume=True, progress=False)
    lines = [json.loads(line) for line in (copy / "metrics.jsonl").read_text().splitlines()]
    assert [m["timesteps"] for m in lines] == [32, 64, 96] and result.epochs == 3
    assert json.loads((copy / "config.json").read_text())["train"]["timesteps"] == 96, "the settings it ends with"
    with pytest.raises(Exception, match="already holds a run: pass --resume"):
        train_visual_rl(task="door", out=copy, size=32, config=TINY, progress=False)


def test_cli_visual_rl_then_eval(tmp_path, capsys):
    out = tmp_path / "cli_rl"
    assert main(["train", "visual-rl", "--task", "door", "--size", "32", "--timesteps", "64",
                 "--envs", "2", "--n-steps", "32", "--batch-size", "32", "--ppo-epochs", "1", "--eval-episodes", "1",
                 "--camera", "fixed", "--dropout", "0.5", "--out", str(out)]) == 0
    assert "held-out success" in capsys.readouterr().out
    stored = read_run_config(out)
    assert (stored.env.camera, stored.model.dropout) == ("fixed", 0.0), "the flags' student, less PPO's dropout"
    assert main(["eval", str(out), "--episodes", "1"]) == 0


def test_the_env_workers_stop_even_when_ctrl_c_left_a_step_half_read():
    venv = _vec_env(EnvConfig(task="door", size=32), RLConfig(envs=2))
    workers = venv.venv
    venv.reset()
    venv.step_async(np.zeros((2, *venv.action_space.shape), dtype=np.float32))
    workers.remotes[0].recv()  # as step_wait does until Ctrl-C lands: SB3's close() would wait for this answer forever
    closer = threading.Thread(target=close_vec_env, args=(venv,), daemon=True)
    closer.start()
    closer.join(timeout=30)
    assert not closer.is_alive() and workers.closed
    assert not any(process.is_alive() for process in workers.processes)


def test_ctrl_c_during_ppo_keeps_the_last_iteration_and_resume_continues(tmp_path, start_cli):
    out = tmp_path / "interrupted"
    argv = [sys.executable, "-m", "dexvil", "train", "visual-rl", "--task", "door", "--size", "32", "--envs", "2",
            "--n-steps", "16", "--batch-size", "32", "--ppo-epochs", "1", "--out", str(out)]
    process, lines, reader = start_cli([*argv, "--timesteps", "100000"])
    wait_for_line(process, lines, "| 64/100000", timeout=400)  # two PPO iterations, two checkpoints
    os.killpg(process.pid, signal.SIGINT)  # as a terminal's Ctrl-C: to the env worker processes too
    assert process.wait(timeout=120) == 130, "".join(lines)
    reader.join(timeout=10)
    text = "".join(lines)
    assert f"is in {out}; rerun with --resume to continue." in text and "dexvil: interrupted: the last checkpoint" in text
    done = [json.loads(line)["timesteps"] for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert len(done) >= 2 and done == [32 * (i + 1) for i in range(len(done))]
    rerun = subprocess.run([*argv, "--timesteps", str(done[-1] + 32), "--resume"], capture_output=True,
                           check=False, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    resumed = [json.loads(line)["timesteps"] for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert resumed == [*done, done[-1] + 32]
