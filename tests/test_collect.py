"""Collection into HDF5, resume, refusal, re-rendering and the dataset reader, on real files."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace

import gymnasium
import h5py
import numpy as np
import pytest
import torch
from conftest import wait_for_line

from dexvil.cli.commands import main
from dexvil.core.errors import ConfigError
from dexvil.data.dataset import DemoDataset, frame_stack_indices, sample_order, window_order
from dexvil.data.hdf5 import ROBOMIMIC_KEYS, DatasetError, open_hdf5, read_env_args
from dexvil.data.inspect import inspect_dataset
from dexvil.jobs.collect import CollectConfig, collect
from dexvil.jobs.render import rerender

SIZE = 32


DOOR_ENV_ARGS = {"task": "door", "cameras": ["vil_camera", "fixed"], "size": SIZE, "quality": "fast", "horizon": 200,
                 "touch": "raw"}


def test_round_trip_layout(door_dataset):
    with h5py.File(door_dataset) as file:
        assert read_env_args(file) == DOOR_ENV_ARGS
        assert file["data"].attrs["format_version"] == 2
        assert sorted(file["data"]) == ["demo_0", "demo_1", "demo_2"]
        for i in range(3):
            demo = file[f"data/demo_{i}"]
            assert demo.attrs["seed"] == i and demo.attrs["num_samples"] == 200 and demo.attrs["source"] == "expert"
            assert demo["actions"].shape == (200, 28) and demo["actions"].dtype == np.float32
            assert demo["states"].dtype == np.float64 and demo["obs/state"].shape == (200, 39)
            assert demo["obs/proprio"].shape == (200, 59) and demo["obs/touch"].shape == (200, 21)
            image = demo["obs/vil_camera_image"]
            assert image.shape == (200, SIZE, SIZE, 3) and image.dtype == np.uint8
            assert image.chunks == (1, SIZE, SIZE, 3) and image.compression == "gzip"
            assert demo["obs/fixed_image"].shape == image.shape
            assert bool(demo["success"][-1]) and demo.attrs["episode_success"]
        assert [n.decode() for n in file["mask/train"][()]] == ["demo_0", "demo_1", "demo_2"]
        assert len(file["mask/valid"][()]) == 0


def test_episode_matches_a_fresh_env_rollout(door_dataset):
    """Stored observations are what the env shows for that seed, at the stored states."""
    import dexvil
    from dexvil.experts import load_expert

    env = dexvil.make_env("door", size=SIZE, frames=1, touch="raw")
    expert = load_expert("door")
    obs, info = env.reset(seed=1)
    with h5py.File(door_dataset) as file:
        demo = file["data/demo_1"]
        for t in range(5):
            assert np.array_equal(demo["obs/vil_camera_image"][t], obs["rgb"][-1])
            assert np.array_equal(demo["obs/touch"][t], obs["touch"])
            assert np.array_equal(demo["obs/state"][t], info["state"])
            assert np.array_equal(demo["states"][t], env.get_sim_state())
            action = expert.act(info["state"])
            assert np.array_equal(demo["actions"][t], action)
            obs, _, _, _, info = env.step(action)


def test_rerender_with_own_camera_and_size_reproduces_frames(door_dataset, tmp_path):
    out = tmp_path / "again.hdf5"
    assert rerender(door_dataset, out, ("vil_camera",), SIZE, workers=2, progress=False) == 3
    with h5py.File(door_dataset) as a, h5py.File(out) as b:
        for i in range(3):
            assert np.array_equal(a[f"data/demo_{i}/obs/vil_camera_image"][()], b[f"data/demo_{i}/obs/vil_camera_image"][()])
            assert np.array_equal(a[f"data/demo_{i}/actions"][()], b[f"data/demo_{i}/actions"][()])
        assert json.loads(b["data"].attrs["env_args"])["cameras"] == ["vil_camera"]
    assert rerender(door_dataset, out, ("vil_camera",), SIZE, progress=False) == 0, "finished: nothing to redo"
    other = tmp_path / "fixed48.hdf5"
    rerender(door_dataset, other, ("fixed",), 48, progress=False)
    with h5py.File(other) as file:
        assert file["data/demo_0/obs/fixed_image"].shape == (200, 48, 48, 3)


def test_mismatched_file_is_refused(door_dataset, tmp_path):
    door_dataset = shutil.copy(door_dataset, tmp_path / "door.hdf5")  # the session's dataset stays read-only
    with pytest.raises(DatasetError, match=r"size: file has 32, asked 64"):
        collect(CollectConfig(task="door", episodes=4, out=door_dataset, cameras=("vil_camera", "fixed"), size=64),
                progress=False)
    with pytest.raises(DatasetError, match=r"task: file has 'door', asked 'pen'"):
        collect(CollectConfig(task="pen", episodes=4, out=door_dataset, cameras=("vil_camera", "fixed"), size=SIZE),
                progress=False)
    with pytest.raises(DatasetError, match=r"seed: file has 0, asked 5"):
        collect(CollectConfig(task="door", episodes=4, out=door_dataset, cameras=("vil_camera", "fixed"), size=SIZE,
                              seed=5), progress=False)
    with h5py.File(door_dataset) as file:
        assert len(file["data"]) == 3, "nothing was written by the refused runs"


def test_frame_stack_indices_clamp_at_episode_starts():
    assert frame_stack_indices([3, 2], 3).tolist() == [[0, 0, 0], [0, 0, 1], [0, 1, 2], [3, 3, 3], [3, 3, 4]]
    assert frame_stack_indices([2, 1], 1).tolist() == [[0], [1], [2]]


def test_demo_dataset_samples_and_stats(door_dataset):
    data = DemoDataset(door_dataset, frames=3, split="train")
    assert len(data) == 600 and data.camera == "vil_camera"
    with h5py.File(door_dataset) as file:
        frames = file["data/demo_1/obs/vil_camera_image"][()]
        actions = np.concatenate([file[f"data/demo_{i}/actions"][()] for i in range(3)])
        proprio = np.concatenate([file[f"data/demo_{i}/obs/proprio"][()] for i in range(3)])
        touch = file["data/demo_1/obs/touch"][()]
        assert json.loads(file["stats"].attrs["demos"]) == ["demo_0", "demo_1", "demo_2"]
    first, later = data[200], data[205]  # demo_1 starts at row 200
    assert torch.equal(first["rgb"], torch.from_numpy(frames[[0, 0, 0]]))
    assert torch.equal(later["rgb"], torch.from_numpy(frames[[3, 4, 5]]))
    assert torch.equal(later["action"], torch.from_numpy(actions[205]))
    assert torch.equal(later["touch"], torch.from_numpy((touch[5] > 0).astype(np.float32)))
    np.testing.assert_allclose(data.stats["action_mean"], actions.mean(0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(data.stats["proprio_std"], proprio.std(0), rtol=1e-4, atol=1e-6)
    batch = data.batch(torch.tensor([0, 205, 599]))
    assert batch["rgb"].shape == (3, 3, SIZE, SIZE, 3) and batch["proprio"].shape == (3, 59)
    raw = DemoDataset(door_dataset, frames=1, split="all", camera="fixed", touch="raw")
    assert raw[205]["rgb"].shape == (1, SIZE, SIZE, 3) and torch.equal(raw[205]["touch"], torch.from_numpy(touch[5]))
    assert "touch" not in DemoDataset(door_dataset, touch="off")[0]
    with pytest.raises(DatasetError, match="no 'valid' episodes"):
        DemoDataset(door_dataset, split="valid")
    with pytest.raises(DatasetError, match="no 'view_1' images"):
        DemoDataset(door_dataset, camera="view_1")


def test_only_success_rejects_and_resumes(tmp_path):
    path = tmp_path / "pen.hdf5"
    config = CollectConfig(task="pen", episodes=6, out=path, size=SIZE, only_success=True)  # seeds 0-5
    report = collect(config, progress=False)
    assert report.kept + report.rejected == 6 and report.rejected >= 1
    with h5py.File(path) as file:
        kept_seeds = sorted(int(file[f"data/{n}"].attrs["seed"]) for n in file["data"])
        assert all(file[f"data/{n}"].attrs["episode_success"] for n in file["data"])
    assert collect(config, progress=False).recorded_now == 0, "rejected episodes are not rolled out again"
    assert inspect_dataset(path).rejected_episodes == report.rejected
    assert len(kept_seeds) == report.kept


def test_top_up_rolls_out_the_next_seeds_until_enough_are_kept(tmp_path):
    config = CollectConfig(task="pen", episodes=4, out=tmp_path / "pen.hdf5", size=SIZE, only_success=True,
                           top_up=True)
    report = collect(config, progress=False)
    assert report.kept == 4 and report.rejected >= 1
    with h5py.File(config.out) as file:
        kept_seeds = sorted(int(file[f"data/{n}"].attrs["seed"]) for n in file["data"])
    assert max(kept_seeds) == 4 + report.rejected - 1, "the failed seeds replaced by the next ones, no more"
    assert collect(config, progress=False).recorded_now == 0, "a rerun has nothing left to roll out"
    hopeless = replace(config, episodes=1, action_noise=5.0, out=tmp_path / "noisy.hdf5")
    with pytest.raises(ConfigError, match="solved 0 of 10 pen episodes"):
        collect(hopeless, progress=False)
    with pytest.raises(ConfigError, match="with --only-success"):
        collect(replace(config, only_success=False, out=tmp_path / "other.hdf5"), progress=False)


def test_dataset_info_and_broken_files(door_dataset, tmp_path, capsys):
    assert main(["dataset", "info", str(door_dataset)]) == 0
    out = capsys.readouterr().out
    assert "episodes 3 (train 3, valid 0)" in out and "source success 1.00" in out
    assert "bytes per frame on disk (3072 raw" in out
    info = inspect_dataset(door_dataset)
    assert info.frames == 600 and not info.broken and 0 < info.bytes_per_frame["vil_camera"] < 3072

    truncated = tmp_path / "truncated.hdf5"
    truncated.write_bytes(door_dataset.read_bytes()[: door_dataset.stat().st_size // 2])
    assert main(["dataset", "info", str(truncated)]) == 2
    err = capsys.readouterr().err
    assert "is not a readable HDF5 dataset" in err and "truncated or corrupt" in err and err.count("\n") == 1

    garbage = tmp_path / "garbage.hdf5"
    garbage.write_bytes(b"not an hdf5 file at all")
    with pytest.raises(DatasetError, match="truncated or corrupt"):
        open_hdf5(garbage)

    damaged = tmp_path / "damaged.hdf5"
    damaged.write_bytes(door_dataset.read_bytes())
    with h5py.File(damaged, "a") as file:
        del file["data/demo_2/obs/fixed_image"]
        file["data"].create_group("demo_7").create_dataset("actions", data=np.zeros((3, 28)))
    info = inspect_dataset(damaged)
    assert info.broken == {"demo_7": "unfinished (interrupted while being written)", "demo_2": "missing obs/fixed_image"}
    assert main(["dataset", "info", str(damaged)]) == 1
    assert "broken: demo_2: missing obs/fixed_image" in capsys.readouterr().out


@pytest.fixture
def small_disk(tmp_path):
    """A real 2 MiB filesystem (tmpfs), grown by remounting."""
    mount = tmp_path / "disk"
    mount.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mount)], capture_output=True,
                             check=False)
    if mounted.returncode:
        pytest.skip("mounting a tmpfs needs root")
    yield mount
    subprocess.run(["umount", str(mount)], check=True)


def test_disk_full_keeps_earlier_episodes(small_disk, capsys):
    path = small_disk / "door.hdf5"
    command = ["collect", "--task", "door", "--episodes", "4", "--size", str(SIZE), "--out", str(path)]
    assert main(command) == 2
    err = capsys.readouterr().err
    assert "Not enough free disk space to write episode" in err and "finished before it are intact" in err
    written = inspect_dataset(path)
    assert 1 <= written.episodes < 4 and not written.broken
    subprocess.run(["mount", "-o", "remount,size=16m", str(small_disk)], check=True)
    assert main(command) == 0
    assert inspect_dataset(path).episodes == 4


def test_disk_full_without_root_through_the_free_space_check(tmp_path, monkeypatch, capsys):
    """The writer's free-space check with a disk that fills after the first episode (no tmpfs needed)."""
    path = tmp_path / "door.hdf5"
    real_usage = shutil.disk_usage
    readings = []

    def filling_disk(folder):
        readings.append(folder)
        usage = real_usage(folder)
        return usage._replace(free=usage.free if len(readings) == 1 else 1024)

    monkeypatch.setattr(shutil, "disk_usage", filling_disk)
    command = ["collect", "--task", "door", "--episodes", "3", "--size", str(SIZE), "--out", str(path), "--workers", "1"]
    assert main(command) == 2
    err = capsys.readouterr().err
    assert "Not enough free disk space to write episode 1" in err and "the 1 episodes finished before it are intact" in err
    assert "0.0 MiB are free" in err
    monkeypatch.undo()
    assert inspect_dataset(path).episodes == 1 and not inspect_dataset(path).broken
    assert main(command) == 0 and inspect_dataset(path).episodes == 3


# --------------------------------------------------------------- kill and resume
def _collect_command(path, episodes, workers):
    return [sys.executable, "-m", "dexvil", "collect", "--task", "door", "--episodes", str(episodes),
            "--size", str(SIZE), "--workers", str(workers), "--out", str(path)]


def _wait_for_progress(process, stderr_lines, episodes_done, timeout=240):
    wait_for_line(process, stderr_lines, f"| {episodes_done}/", timeout)


@pytest.fixture
def start_collect(start_cli):
    """Starts `dexvil collect` with 2 workers in a subprocess (see `start_cli`)."""
    return lambda path, episodes: start_cli(_collect_command(path, episodes, 2))


def _running(pid):
    try:
        with open(f"/proc/{pid}/status") as status:
            return "zombie" not in status.read().lower()
    except FileNotFoundError:
        return False


def _children(pid):
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, check=False, text=True).stdout
    return [int(p) for p in out.split()]


def test_killed_worker_is_reported_and_its_episode_retried(tmp_path, start_collect):
    path = tmp_path / "workers.hdf5"
    process, lines, reader = start_collect(path, 5)
    _wait_for_progress(process, lines, 1)
    workers = [p for p in _children(process.pid) if "spawn_main" in open(f"/proc/{p}/cmdline").read()]
    assert len(workers) == 2
    os.kill(workers[0], signal.SIGKILL)
    assert process.wait(timeout=300) == 0, "".join(lines)
    reader.join(timeout=10)
    # Busy, its episode is retried; idle (between episodes), it is replaced. Either way it is reported (a real
    # kill lands at any moment: test_workers.py pins each branch down deterministically).
    output = "".join(lines)
    assert ("failed (worker process died (exit code -9)); retrying it once" in output
            or "a worker process died while idle (exit code -9); started a new one" in output), output
    with h5py.File(path) as file:
        assert sorted(int(file[f"data/{n}"].attrs["seed"]) for n in file["data"]) == [0, 1, 2, 3, 4]


def test_ctrl_c_saves_finished_episodes_and_says_how_to_resume(tmp_path, start_collect):
    path = tmp_path / "interrupted.hdf5"
    # 40 episodes: far more than can finish between the first progress line and the signal, however light the load.
    process, lines, reader = start_collect(path, 40)
    _wait_for_progress(process, lines, 1)
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=60) == 130, "".join(lines)
    reader.join(timeout=10)
    saved = inspect_dataset(path)
    assert f"dexvil: interrupted: {saved.episodes} of 40 episodes are saved in {path}; rerun the same command to " \
           "resume." in "".join(lines)
    assert 1 <= saved.episodes < 40 and not saved.broken


def test_killed_parent_leaves_a_readable_file_and_rerun_resumes(tmp_path, start_collect):
    path = tmp_path / "parent.hdf5"
    process, lines, _ = start_collect(path, 6)
    _wait_for_progress(process, lines, 2)
    workers = _children(process.pid)
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    deadline = time.time() + 30
    while any(_running(p) for p in workers) and time.time() < deadline:
        time.sleep(0.2)
    assert not any(_running(p) for p in workers), "workers exit when their parent is gone"
    interrupted = inspect_dataset(path)
    assert 2 <= interrupted.episodes < 6 and set(interrupted.broken) <= {f"demo_{i}" for i in range(6)}
    rerun = subprocess.run(_collect_command(path, 6, 2), capture_output=True, check=False, text=True,
                           timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"this run recorded {6 - interrupted.episodes} episodes" in rerun.stdout
    resumed = inspect_dataset(path)
    assert resumed.episodes == 6 and not resumed.broken
    with h5py.File(path) as file:
        seeds = sorted(int(file[f"data/{n}"].attrs["seed"]) for n in file["data"])
        assert seeds == list(range(6))


def test_cli_collect_and_render(tmp_path, capsys):
    path, views = tmp_path / "pen.hdf5", tmp_path / "pen_views.hdf5"
    assert main(["collect", "--task", "pen", "--episodes", "2", "--size", str(SIZE), "--out", str(path),
                 "--action-noise", "0.1", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "2/2 episodes finished, 2 kept; this run recorded 2 episodes" in out and "frames/s" in out
    with h5py.File(path) as file:
        demo = file["data/demo_0"]
        assert demo.attrs["seed"] == 3 and demo.attrs["action_noise"] == pytest.approx(0.1)
        assert not np.array_equal(demo["actions"][()], demo["executed_actions"][()]), "noise is executed, labels clean"
    assert main(["render", "--dataset", str(path), "--camera", "view_1", "--camera", "view_4", "--size", "24",
                 "--out", str(views), "--workers", "2"]) == 0
    assert "2 episodes rendered from view_1, view_4 at 24×24" in capsys.readouterr().out
    with h5py.File(views) as file:
        assert file["data/demo_1/obs/view_4_image"].shape == (100, 24, 24, 3)
    assert main(["render", "--dataset", str(path), "--camera", "view_9", "--out", str(views)]) == 2
    assert "Unknown camera 'view_9' for task 'pen'" in capsys.readouterr().err


def test_frame_batches_hold_each_distinct_frame_once(door_dataset):
    data = DemoDataset(door_dataset, frames=3, split="train")
    indices = torch.tensor([5, 6, 7, 205, 0, 1])
    batch, frames = data.batch(indices), data.frame_batch(indices)
    assert torch.equal(frames["frames"][frames["stacks"]], batch["rgb"])
    assert len(frames["frames"]) == 5 + 3 + 2  # rows 3-7; 203-205; 0-1 (0 repeated at the episode start)
    assert frames["frame_episodes"].tolist() == [0, 0, 0, 0, 0, 0, 0, 1, 1, 1]
    assert torch.equal(frames["action"], batch["action"]) and torch.equal(frames["touch"], batch["touch"])


def test_window_order_is_a_permutation_of_runs_within_episodes():
    lengths = [50, 37, 64]
    order = window_order(lengths, 16, torch.Generator().manual_seed(0))
    assert sorted(order.tolist()) == list(range(sum(lengths)))
    episode = np.repeat(np.arange(3), lengths)[order.numpy()]
    runs = np.split(order.numpy(), np.flatnonzero((np.diff(order.numpy()) != 1) | (np.diff(episode) != 0)) + 1)
    assert all(len(run) <= 16 for run in runs) and np.mean([len(run) for run in runs]) > 10
    assert all(len(set(np.repeat(np.arange(3), lengths)[run])) == 1 for run in runs), "a run stays in its episode"
    other = window_order(lengths, 16, torch.Generator().manual_seed(1))
    assert not torch.equal(order, other), "another seed, other cuts and order"


def test_bad_sampler_settings_are_refused(door_dataset):
    data = DemoDataset(door_dataset, frames=3, split="train")
    generator = torch.Generator().manual_seed(0)
    with pytest.raises(ValueError, match="Unknown sampler 'random': choose one of windows, iid"):
        sample_order(data, "random", 16, generator)
    with pytest.raises(DatasetError, match=r"window of 500 steps is longer than .*shortest episode \(200 steps\): "
                       r"choose --window 200 or less, or --sampler iid"):
        sample_order(data, "windows", 500, generator)
    with pytest.raises(ValueError, match="window must be at least 1 step, got --window 0"):
        sample_order(data, "windows", 0, generator)
    assert sorted(sample_order(data, "iid", 500, generator).tolist()) == list(range(len(data)))


def test_dataset_info_json(door_dataset, capsys):
    assert main(["dataset", "info", str(door_dataset), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["task"], info["cameras"], info["size"], info["episodes"], info["frames"]) == (
        "door", ["vil_camera", "fixed"], SIZE, 3, 600)
    assert info["source_success_rate"] == 1.0 and info["broken"] == {} and info["raw_bytes_per_frame"] == 3072
    assert set(info["bytes_per_frame"]) == {"vil_camera", "fixed"}


@pytest.mark.parametrize("compression", ["lzf", "none"])
def test_other_frame_compressions_store_the_same_frames(compression, door_dataset, tmp_path, capsys):
    out = tmp_path / f"{compression}.hdf5"
    assert main(["collect", "--task", "door", "--episodes", "1", "--size", str(SIZE), "--camera", "vil_camera",
                 "--compression", compression, "--workers", "1", "--out", str(out)]) == 0
    with h5py.File(out) as file, h5py.File(door_dataset) as reference:
        image = file["data/demo_0/obs/vil_camera_image"]
        assert image.compression == (None if compression == "none" else "lzf")
        np.testing.assert_array_equal(image[()], reference["data/demo_0/obs/vil_camera_image"][()])
    raw = inspect_dataset(out).bytes_per_frame["vil_camera"]
    assert (raw >= 3072) if compression == "none" else (raw < 3072)


def test_every_field_robomimic_reads(door_dataset):
    """robomimic's file_utils/env_utils/dataset read these (robomimic 0.3 and its v0.5 source)."""
    with h5py.File(door_dataset) as file:
        data = file["data"]
        env_meta = json.loads(data.attrs["env_args"])
        assert env_meta["env_name"] == "dexvil/Door-v0" and env_meta["type"] == 2  # robomimic's EnvType.GYM_TYPE
        assert "env_lang" not in env_meta["env_kwargs"]
        demos = list(data.keys())
        assert demos[0] == "demo_0", "robomimic takes its shapes from the first key under /data"
        assert int(data.attrs["total"]) == sum(int(data[name].attrs["num_samples"]) for name in demos) == 600
        for split in ("train", "valid"):
            assert all(name.decode() in data for name in file[f"mask/{split}"][()])
        for name in demos:
            demo = data[name]
            steps = int(demo.attrs["num_samples"])
            assert demo["actions"].ndim == 2 and len(demo["actions"]) == steps
            assert len(demo["rewards"]) == len(demo["dones"]) == steps
            for key in ("vil_camera_image", "fixed_image", "proprio", "touch"):
                assert len(demo[f"obs/{key}"]) == steps
        first = {key: data[f"demo_0/obs/{key}"][0] for key in ("vil_camera_image", "proprio", "touch")}
        seed = int(data["demo_0"].attrs["seed"])
    # env_name + env_kwargs make the env that recorded the first camera's frames.
    env = gymnasium.make(env_meta["env_name"], **env_meta["env_kwargs"])
    try:
        obs, _ = env.reset(seed=seed)
    finally:
        env.close()
    assert np.array_equal(obs["rgb"][-1], first["vil_camera_image"])
    assert np.allclose(obs["proprio"], first["proprio"]) and np.array_equal(obs["touch"], first["touch"])


def test_format_version_1_files_read_and_resume_as_version_2(door_dataset, tmp_path):
    path = shutil.copy(door_dataset, tmp_path / "door.hdf5")
    with h5py.File(path, "a") as file:  # what dexvil wrote before robomimic's keys
        data = file["data"]
        stored = json.loads(data.attrs["env_args"])
        data.attrs["env_args"] = json.dumps({k: v for k, v in stored.items() if k not in ROBOMIMIC_KEYS})
        data.attrs["format_version"] = 1
        del data.attrs["total"]
    with h5py.File(path) as file:
        assert read_env_args(file) == DOOR_ENV_ARGS
    assert len(DemoDataset(path, frames=3, split="all")) == 600
    collect(CollectConfig(task="door", episodes=4, out=path, cameras=("vil_camera", "fixed"), size=SIZE),
            progress=False)
    with h5py.File(path) as file:
        data = file["data"]
        assert data.attrs["format_version"] == 2 and json.loads(data.attrs["env_args"]) == stored
        assert int(data.attrs["total"]) == 800


def test_ctrl_c_during_render_keeps_rendered_episodes_and_the_rerun_resumes(tmp_path, start_cli):
    source = tmp_path / "source.hdf5"
    collect(CollectConfig(task="door", episodes=8, out=source, size=SIZE, workers=2), progress=False)
    out = tmp_path / "views.hdf5"
    argv = [sys.executable, "-m", "dexvil", "render", "--dataset", str(source), "--out", str(out), "--camera",
            "fixed", "--size", "32", "--workers", "1"]  # ~1 s per episode
    process, lines, reader = start_cli(argv)
    wait_for_line(process, lines, "| 1/8", timeout=300)  # ends when the bar moves on: most are left
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=60) == 130, "".join(lines)
    reader.join(timeout=10)
    saved = inspect_dataset(out)
    assert f"dexvil: interrupted: {saved.episodes} of 8 episodes are rendered in {out}; rerun the same command " \
           "to resume." in "".join(lines)
    assert 1 <= saved.episodes < 8 and not saved.broken
    rerun = subprocess.run(argv, capture_output=True, check=False, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{8 - saved.episodes} episodes rendered" in rerun.stdout and inspect_dataset(out).episodes == 8
