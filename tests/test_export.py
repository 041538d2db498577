"""`dataset export --format lerobot`: the LeRobot v3.0 folder holds the HDF5 arrays exactly and the frames
within the stated decode error (LeRobot's own reader opens it in scripts/check_lerobot.sh)."""

import json

import imageio.v2 as imageio
import numpy as np
import pyarrow.parquet as pq
import pytest

from dexvil.cli.commands import main
from dexvil.core.tasks import TASKS
from dexvil.data.hdf5 import DemoWriter, image_key, open_hdf5, read_env_args, split_demos
from dexvil.export import lerobot
from dexvil.export.lerobot import ExportError, export_lerobot, image_feature
from dexvil.sim.env import VisualHandEnv

CAMERAS = ("vil_camera", "fixed")
MEAN_LEVELS, MAX_LEVELS = 0.5, 2
"""Decode error of yuv444p crf 0, |decoded − stored| in uint8 levels (measured: mean 0.26–0.34, max 2)."""


@pytest.fixture(scope="module")
def exported(door_dataset, tmp_path_factory):
    return export_lerobot(door_dataset, tmp_path_factory.mktemp("lerobot") / "door", progress=False)


@pytest.fixture(scope="module")
def stored(door_dataset):
    """The session dataset's arrays, by HDF5 path, one list entry per episode."""
    keys = ("obs/proprio", "obs/touch", "actions", "rewards", "dones", "success", *map(image_key, CAMERAS))
    with open_hdf5(door_dataset) as file:
        return {key: [file[f"data/{name}/{key}"][()] for name in split_demos(file, "all")] for key in keys}


def _column(table, name):
    column = table.column(name).combine_chunks()
    if hasattr(column, "flatten"):  # fixed-size list → (rows, size)
        return column.flatten().to_numpy().reshape(len(column), -1)
    return column.to_numpy(zero_copy_only=False)


def _episodes(root):
    return pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()


def test_rows_equal_the_hdf5_arrays(exported, stored):
    table = pq.read_table(exported.path / "data/chunk-000/file-000.parquet")
    every = {key: np.concatenate(values) for key, values in stored.items()}
    assert table.num_rows == exported.frames == 600
    assert np.array_equal(_column(table, "observation.state"), every["obs/proprio"])
    assert np.array_equal(_column(table, "action"), every["actions"])
    touch = _column(table, "observation.touch")
    assert touch.dtype == np.float32 and np.array_equal(touch, (every["obs/touch"] > 0).astype(np.float32))
    assert touch.any() and not touch.all(), "binary contact with some contacts"
    assert np.array_equal(_column(table, "next.reward"), every["rewards"])
    assert np.array_equal(_column(table, "next.done"), every["dones"].astype(bool))
    assert np.array_equal(_column(table, "next.success"), every["success"])
    frame_index = np.concatenate([np.arange(200)] * 3)
    assert np.array_equal(_column(table, "frame_index"), frame_index)
    assert np.array_equal(_column(table, "timestamp"), (frame_index / 100).astype(np.float32))
    assert np.array_equal(_column(table, "episode_index"), np.repeat([0, 1, 2], 200))
    assert np.array_equal(_column(table, "index"), np.arange(600))
    assert not _column(table, "task_index").any()


def test_metadata_is_consistent(exported, stored):
    meta = exported.path / "meta"
    info = json.loads((meta / "info.json").read_text())
    assert (info["codebase_version"], info["total_episodes"], info["total_frames"], info["total_tasks"]) == (
        "v3.0", 3, 600, 1)
    assert info["fps"] == exported.fps == VisualHandEnv.metadata["render_fps"] == 100
    assert info["splits"] == {"train": "0:3"}
    features = info["features"]
    state, touch, action = (features[key] for key in ("observation.state", "observation.touch", "action"))
    assert state["shape"] == [59] and len(state["names"]) == 59 and state["names"][-1] == "palm.z"
    assert touch["shape"] == [21] and all(name.startswith("ST_Tch_") for name in touch["names"])
    assert action["shape"] == [28] and len(set(action["names"])) == 28
    for camera in CAMERAS:
        video = features[image_feature(camera)]
        assert video["dtype"] == "video" and video["shape"] == [32, 32, 3]
        assert video["info"] | {"video.codec": "h264", "video.pix_fmt": "yuv444p", "video.fps": 100} == video["info"]
    schema = pq.read_schema(exported.path / info["data_path"].format(chunk_index=0, file_index=0))
    assert schema.names == [key for key, feature in features.items() if feature["dtype"] != "video"]

    episodes = _episodes(exported.path)
    assert [row["dexvil/demo"] for row in episodes] == ["demo_0", "demo_1", "demo_2"]
    assert [(row["dataset_from_index"], row["dataset_to_index"], row["length"]) for row in episodes] == [
        (0, 200, 200), (200, 400, 200), (400, 600, 200)]
    assert all(row["tasks"] == [TASKS["door"].description] for row in episodes)
    assert np.allclose(episodes[1]["stats/action/mean"], stored["actions"][1].mean(0))
    tasks = pq.read_table(meta / "tasks.parquet")
    assert tasks.to_pylist() == [{"task": TASKS["door"].description, "task_index": 0}]
    assert tasks.schema.pandas_metadata["index_columns"] == ["task"], "pandas reads the task strings as the index"
    assert all(spec.description for spec in TASKS.values())

    stats = json.loads((meta / "stats.json").read_text())
    assert set(stats) == set(features)
    proprio = np.concatenate(stored["obs/proprio"]).astype(np.float64)
    assert np.allclose(stats["observation.state"]["mean"], proprio.mean(0))
    assert np.allclose(stats["observation.state"]["std"], proprio.std(0))
    assert stats["observation.state"]["q90"] == np.quantile(proprio, 0.9, axis=0, method="inverted_cdf").tolist()
    assert stats["observation.state"]["count"] == [600] and stats["timestamp"]["max"] == [pytest.approx(1.99)]
    pixels = np.concatenate(stored[image_key("fixed")]).reshape(-1, 3)
    image = {key: np.array(value) for key, value in stats[image_feature("fixed")].items()}
    assert image["mean"].shape == (3, 1, 1) and image["count"].tolist() == [600]
    assert np.allclose(image["mean"].ravel(), pixels.mean(0) / 255)
    assert np.allclose(image["std"].ravel(), pixels.std(0) / 255)
    for key, q in lerobot.QUANTILES.items():
        assert np.array_equal(image[key].ravel(), np.quantile(pixels, q, axis=0, method="inverted_cdf") / 255)


def test_frames_decode_within_tolerance_at_their_episodes_timestamps(exported, stored):
    episodes = _episodes(exported.path)
    for camera in CAMERAS:
        key = image_feature(camera)
        decoded = np.stack(imageio.mimread(exported.path / f"videos/{key}/chunk-000/file-000.mp4", memtest=False))
        assert decoded.shape == (600, 32, 32, 3)
        for row, frames in zip(episodes, stored[image_key(camera)], strict=True):
            first, last = (round(row[f"videos/{key}/{end}_timestamp"] * exported.fps) for end in ("from", "to"))
            assert (first, last) == (row["dataset_from_index"], row["dataset_to_index"])
            error = np.abs(decoded[first:last].astype(int) - frames)
            assert error.mean() <= MEAN_LEVELS and error.max() <= MAX_LEVELS, (camera, error.mean(), error.max())
            shifted = np.abs(decoded[first + 1:last].astype(int) - frames[:-1])
            assert shifted.mean() > 2 * error.mean(), "each timestamp maps to its own step's frame"


def test_files_roll_over_at_their_size_limit(door_dataset, stored, tmp_path):
    out = tmp_path / "small"
    report = export_lerobot(door_dataset, out, cameras=("fixed",), progress=False, data_file_mb=0.01,
                            video_file_mb=0.01)
    key = image_feature("fixed")
    episodes = _episodes(out)
    assert [row["data/file_index"] for row in episodes] == [row[f"videos/{key}/file_index"] for row in episodes] == [
        0, 1, 2]
    assert all(row[f"videos/{key}/from_timestamp"] == 0 and row["data/chunk_index"] == 0 for row in episodes)
    assert json.loads((out / "meta/info.json").read_text())["video_files_size_in_mb"] == 0.01
    assert image_feature("vil_camera") not in json.loads((out / "meta/info.json").read_text())["features"]
    rows = pq.read_table(out / "data/chunk-000/file-002.parquet")
    assert np.array_equal(_column(rows, "index"), np.arange(400, 600))
    decoded = np.stack(imageio.mimread(out / f"videos/{key}/chunk-000/file-001.mp4", memtest=False))
    assert np.abs(decoded.astype(int) - stored[image_key("fixed")][1]).max() <= MAX_LEVELS
    assert report.frames == 600 and report.cameras == ("fixed",)


def test_refusals_leave_nothing_behind(door_dataset, exported, tmp_path, monkeypatch):
    with pytest.raises(ExportError, match="already exists: choose another --out, or delete it"):
        export_lerobot(door_dataset, exported.path, progress=False)
    with pytest.raises(ExportError, match=r"has no 'top' frames: choose from vil_camera, fixed\."):
        export_lerobot(door_dataset, tmp_path / "a", cameras=("top",), progress=False)
    empty = tmp_path / "empty.hdf5"
    with open_hdf5(door_dataset) as file:
        DemoWriter(empty, read_env_args(file)).close()
    with pytest.raises(ExportError, match="has no finished episodes to export"):
        export_lerobot(empty, tmp_path / "b", progress=False)

    def interrupted(self, index, *args):
        if index == 1:
            raise KeyboardInterrupt
        return add_episode(self, index, *args)

    add_episode = lerobot._Writer.add_episode
    monkeypatch.setattr(lerobot._Writer, "add_episode", interrupted)
    with pytest.raises(KeyboardInterrupt):
        export_lerobot(door_dataset, tmp_path / "c", progress=False)
    assert sorted(path.name for path in tmp_path.iterdir()) == ["empty.hdf5"], "no DIR, no DIR.partial-<pid>"
    monkeypatch.setattr(lerobot, "pa", None)
    with pytest.raises(ExportError, match=r"needs pyarrow: pip install 'dexvil\[lerobot\]'"):
        export_lerobot(door_dataset, tmp_path / "d", progress=False)


def test_cli_exports_and_refuses_an_existing_folder(door_dataset, tmp_path, capsys):
    out = tmp_path / "door"
    argv = ["dataset", "export", str(door_dataset), "--format", "lerobot", "--out", str(out), "--camera", "vil_camera"]
    assert main(argv) == 0
    assert "LeRobot v3.0 dataset, 3 episodes, 600 frames at 100 fps, videos of vil_camera" in capsys.readouterr().out
    assert [path.name for path in (out / "videos").iterdir()] == [image_feature("vil_camera")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("dexvil: error: ") and "already exists" in err and err.count("\n") == 1
