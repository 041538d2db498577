"""Export a dexvil dataset as a LeRobotDataset (LeRobot's v3.0 layout), so LeRobot's tools can train on it.

```
DIR/meta/info.json                         codebase_version v3.0, fps, features (dtype, shape, names)
DIR/meta/stats.json                        per feature: min, max, mean, std, count, q01 q10 q50 q90 q99
DIR/meta/tasks.parquet                     the task's sentence → task_index (a pandas frame indexed by task)
DIR/meta/episodes/chunk-000/file-000.parquet   per episode: length, its rows and video spans, its stats
DIR/data/chunk-000/file-000.parquet        one row per step
DIR/videos/observation.images.<camera>/chunk-000/file-000.mp4   the episodes back to back
```

Row t holds what the student saw before action t and what followed it: `observation.state`
(proprioception), `observation.touch` (binary contact, raw > 0: what dexvil's students are fed),
`action` (the expert's label, as dexvil trains on), `next.reward`, `next.done`, `next.success`.
Frames are H.264 in yuv444p at crf 0 (lossless in YUV: only the RGB↔YUV rounding remains; decoded
frames measure mean 0.26–0.34, max 2 uint8 levels off) with a keyframe every 2 frames, LeRobot's choice
for random access. A data or video file is closed once it
holds `data_file_mb` / `video_file_mb` and the next episode starts the next file (chunk-NNN/file-NNN).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import imageio.v2 as imageio
import numpy as np
from tqdm import tqdm

from dexvil.core.errors import DexvilError
from dexvil.core.tasks import TaskSpec, get_task
from dexvil.data.hdf5 import image_key, open_hdf5, read_env_args, split_demos
from dexvil.sim.env import make_env

try:
    import pyarrow as pa
    import pyarrow.parquet as pq
except ImportError:  # the optional extra: export_lerobot says how to install it
    pa = pq = None

CODEBASE_VERSION = "v3.0"
ROBOT_TYPE = "adroit_hand"
CHUNKS_SIZE = 1000
"""Files per chunk folder, and LeRobot's default file sizes (MB) before the next file starts."""
DATA_FILE_MB = 100
VIDEO_FILE_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
PIX_FMT = "yuv444p"
CRF = 0
GOP = 2
_ARROW_TYPES = {"float32": "float32", "int64": "int64", "bool": "bool_"}


def task_text(spec: TaskSpec) -> str:
    """LeRobot's natural-language task string of a dexvil task: its description, else its name."""
    return spec.description or spec.name


class ExportError(DexvilError):
    """A dataset cannot be exported as asked."""


@dataclass(frozen=True)
class LeRobotExport:
    """What `export_lerobot` wrote."""

    path: Path
    episodes: int
    frames: int
    """Steps (rows), each with one frame per camera."""
    fps: int
    cameras: tuple[str, ...]
    seconds: float

    def describe(self) -> str:
        return (f"{self.path}: LeRobot v3.0 dataset, {self.episodes} episodes, {self.frames} frames at {self.fps} "
                f"fps, videos of {', '.join(self.cameras)}, in {self.seconds:.1f} s")


def image_feature(camera: str) -> str:
    """LeRobot's feature name of a camera's frames."""
    return f"observation.images.{camera}"


def export_lerobot(
    dataset: Path,
    out: Path,
    cameras: tuple[str, ...] | None = None,
    progress: bool = True,
    *,
    data_file_mb: float = DATA_FILE_MB,
    video_file_mb: float = VIDEO_FILE_MB,
) -> LeRobotExport:
    """Write the finished episodes of `dataset` into the new folder `out`, with videos of `cameras` (default: all).

    The folder is written as `out.partial-<pid>` and renamed into place when complete, so an
    interrupted export leaves no `out` that looks valid.
    """
    if pa is None:
        raise ExportError("Exporting to LeRobot needs pyarrow: pip install 'dexvil[lerobot]'.")
    dataset, out = Path(dataset), Path(out)
    if out.exists():
        raise ExportError(f"{out} already exists: choose another --out, or delete it first.")
    start = time.perf_counter()
    with open_hdf5(dataset) as file:
        env_args = read_env_args(file)
        cameras = _check_cameras(dataset, env_args["cameras"], cameras)
        demos = split_demos(file, "all")
        if not demos:
            raise ExportError(f"{dataset} has no finished episodes to export.")
        spec = get_task(env_args["task"])
        names, fps = _simulator_facts(spec)
        features = _features(names, env_args["size"], cameras, fps)
        partial = out.with_name(f"{out.name}.partial-{os.getpid()}")
        try:
            writer = _Writer(partial, features, fps, task_text(spec), cameras, data_file_mb, video_file_mb)
            try:
                with tqdm(demos, desc="export", unit="ep", disable=not progress, dynamic_ncols=True) as bar:
                    for index, name in enumerate(bar):
                        writer.add_episode(index, name, file[f"data/{name}"])
                        bar.set_postfix(frames_per_s=f"{writer.frames / (time.perf_counter() - start):.0f}")
            finally:
                writer.close()
            writer.write_metadata()
            partial.rename(out)
        except BaseException:
            shutil.rmtree(partial, ignore_errors=True)
            raise
    return LeRobotExport(out, len(demos), writer.frames, fps, cameras, time.perf_counter() - start)


def _check_cameras(dataset: Path, stored: list[str], asked: tuple[str, ...] | None) -> tuple[str, ...]:
    if asked is None:
        return tuple(stored)
    unknown = [camera for camera in asked if camera not in stored]
    if unknown:
        raise ExportError(f"{dataset} has no {unknown[0]!r} frames: choose from {', '.join(stored)}.")
    return tuple(dict.fromkeys(asked))


def _simulator_facts(spec: TaskSpec) -> tuple[dict[str, list[str]], int]:
    """The names of each vector feature's entries, and the control rate, read from the task's MuJoCo model.

    An env step advances the simulator by frame_skip × timestep (5 × 0.002 s in Adroit): that is the fps.
    """
    env = make_env(spec.name, camera=None)
    try:
        model = env.model
        joints = [model.joint(i).name for i in range(spec.robot_dof)]
        names = {
            "observation.state": [f"{joint}.pos" for joint in joints] + [f"{joint}.vel" for joint in joints]
            + ["palm.x", "palm.y", "palm.z"],
            "observation.touch": [model.sensor(int(np.searchsorted(model.sensor_adr, i))).name
                                  for i in spec.touch_sensors],
            "action": [model.actuator(i).name for i in range(model.nu)],
        }
        fps = round(1 / env._sim.dt)  # the gymnasium-robotics env VisualHandEnv steps: frame_skip × timestep
    finally:
        env.close()
    return names, fps


def _features(names: dict[str, list[str]], size: int, cameras: tuple[str, ...], fps: int) -> dict[str, dict]:
    """info.json's features: the vectors and scalars of each row, then the videos, then LeRobot's indices."""
    features: dict[str, dict] = {
        key: {"dtype": "float32", "shape": [len(entries)], "names": entries} for key, entries in names.items()
    }
    for key, dtype in (("next.reward", "float32"), ("next.done", "bool"), ("next.success", "bool")):
        features[key] = {"dtype": dtype, "shape": [1], "names": None}
    for camera in cameras:
        features[image_feature(camera)] = {
            "dtype": "video",
            "shape": [size, size, 3],
            "names": ["height", "width", "channels"],
            "info": {"video.height": size, "video.width": size, "video.codec": "h264", "video.pix_fmt": PIX_FMT,
                     "video.is_depth_map": False, "video.fps": fps, "video.channels": 3, "has_audio": False},
        }
    for key, dtype in (("timestamp", "float32"), ("frame_index", "int64"), ("episode_index", "int64"),
                       ("index", "int64"), ("task_index", "int64")):
        features[key] = {"dtype": dtype, "shape": [1], "names": None}
    return features


def _episode_columns(group: h5py.Group, episode: int, first_row: int, fps: int) -> dict[str, np.ndarray]:
    """The data rows of one stored episode, by feature."""
    steps = np.arange(int(group.attrs["num_samples"]))
    return {
        "observation.state": group["obs/proprio"][()],
        "observation.touch": group["obs/touch"][()] > 0,
        "action": group["actions"][()],
        "next.reward": group["rewards"][()],
        "next.done": group["dones"][()],
        "next.success": group["success"][()],
        "timestamp": steps / fps,
        "frame_index": steps,
        "episode_index": np.full(len(steps), episode),
        "index": first_row + steps,
        "task_index": np.zeros(len(steps)),  # one task per dexvil dataset
    }


def _stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """LeRobot's statistics of a feature over rows: per entry for (T, D) values, shape (1,) for (T,) ones."""
    values = np.asarray(values, np.float64).reshape(len(values), -1)
    stats = {"min": values.min(0), "max": values.max(0), "mean": values.mean(0), "std": values.std(0),
             "count": np.array([len(values)])}
    quantiles = np.quantile(values, list(QUANTILES.values()), axis=0, method="inverted_cdf")
    return {**stats, **dict(zip(QUANTILES, quantiles, strict=True))}


def _histogram(frames: np.ndarray) -> np.ndarray:
    """(3, 256) counts of each channel's uint8 values in (T, H, W, 3) frames."""
    return np.stack([np.bincount(frames[..., channel].ravel(), minlength=256) for channel in range(3)])


def _image_stats(histogram: np.ndarray, frames: int) -> dict[str, np.ndarray]:
    """LeRobot's image statistics, per channel in [0, 1] with shape (3, 1, 1), exact from the histogram.

    The quantiles are `np.quantile(..., method="inverted_cdf")` of the pixel values; count is frames.
    """
    levels = np.arange(256) / 255
    pixels = histogram.sum(1)
    mean = histogram @ levels / pixels
    cumulative = histogram.cumsum(1)
    stats = {
        "min": levels[(histogram > 0).argmax(1)],
        "max": levels[255 - (histogram[:, ::-1] > 0).argmax(1)],
        "mean": mean,
        "std": np.sqrt(np.maximum(histogram @ levels**2 / pixels - mean**2, 0.0)),
        **{key: levels[[np.searchsorted(row, q * n) for row, n in zip(cumulative, pixels, strict=True)]]
           for key, q in QUANTILES.items()},
    }
    return {**{key: value.reshape(3, 1, 1) for key, value in stats.items()}, "count": np.array([frames])}


def _as_lists(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, list]]:
    return {feature: {key: value.tolist() for key, value in values.items()} for feature, values in stats.items()}


class _RollingFiles:
    """One stream's files (the data, or one camera's video) named chunk-NNN/file-NNN.

    A file is closed once it holds `limit_mb` on disk (video writers flush every packet, so that
    lags by a few frames); the next episode then starts the next file.
    """

    def __init__(self, root: Path, pattern: str, limit_mb: float, open_file: Callable[[Path], Any]) -> None:
        self._root, self._pattern, self._limit, self._open = root, pattern, limit_mb * 2**20, open_file
        self.chunk, self.file, self.rows = 0, 0, 0
        self._handle: Any = None
        self._path: Path | None = None

    def reserve(self, rows: int) -> tuple[Any, int]:
        """The open file to append `rows` rows to, and the row at which they start in it."""
        if self._handle is not None and _size(self._path) >= self._limit:
            self.close()
            self.chunk, self.file = (self.chunk + 1, 0) if self.file == CHUNKS_SIZE - 1 else (self.chunk, self.file + 1)
        if self._handle is None:
            self._path = self._root / self._pattern.format(chunk_index=self.chunk, file_index=self.file)
            self._path.parent.mkdir(parents=True, exist_ok=True)
            self._handle, self.rows = self._open(self._path), 0
        start, self.rows = self.rows, self.rows + rows
        return self._handle, start

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None


class _Writer:
    """Appends episodes to the data and video files; collects the episodes table and the statistics."""

    def __init__(self, root: Path, features: dict[str, dict], fps: int, task: str, cameras: tuple[str, ...],
                 data_file_mb: float, video_file_mb: float) -> None:
        self.root, self.features, self.fps, self.task, self.cameras = root, features, fps, task, cameras
        self.data_file_mb, self.video_file_mb = data_file_mb, video_file_mb
        self.frames = 0
        self._columns = [key for key, feature in features.items() if feature["dtype"] != "video"]
        self._schema = pa.schema([_arrow_field(key, features[key]) for key in self._columns])
        root.mkdir(parents=True)
        self._data = _RollingFiles(root, DATA_PATH, data_file_mb,
                                   lambda path: pq.ParquetWriter(path, self._schema, compression="snappy"))
        self._videos = {
            camera: _RollingFiles(root, VIDEO_PATH.replace("{video_key}", image_feature(camera)), video_file_mb,
                                  lambda path: _open_video(path, fps))
            for camera in cameras
        }
        self._episodes: list[dict[str, Any]] = []
        self._values: dict[str, list[np.ndarray]] = {key: [] for key in self._columns}
        self._histograms = {camera: np.zeros((3, 256), np.int64) for camera in cameras}

    def add_episode(self, index: int, name: str, group: h5py.Group) -> None:
        columns = {key: np.asarray(values, self.features[key]["dtype"])
                   for key, values in _episode_columns(group, index, self.frames, self.fps).items()}
        length = len(columns["index"])
        writer, _ = self._data.reserve(length)
        writer.write_table(self._table(columns))
        row: dict[str, Any] = {
            "episode_index": index, "tasks": [self.task], "length": length,
            "data/chunk_index": self._data.chunk, "data/file_index": self._data.file,
            "dataset_from_index": self.frames, "dataset_to_index": self.frames + length,
        }
        stats = {key: _stats(columns[key]) for key in self._columns}
        for camera in self.cameras:
            frames = group[image_key(camera)][()]
            video, first = self._videos[camera].reserve(length)
            for frame in frames:
                video.append_data(frame)
            key = image_feature(camera)
            row |= {f"videos/{key}/chunk_index": self._videos[camera].chunk,
                    f"videos/{key}/file_index": self._videos[camera].file,
                    f"videos/{key}/from_timestamp": first / self.fps,
                    f"videos/{key}/to_timestamp": (first + length) / self.fps}
            histogram = _histogram(frames)
            self._histograms[camera] += histogram
            stats[key] = _image_stats(histogram, length)
        row |= {f"stats/{key}/{stat}": value for key, values in _as_lists(stats).items()
                for stat, value in values.items()}
        row |= {"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                "dexvil/demo": name, "dexvil/seed": int(group.attrs["seed"])}
        self._episodes.append(row)
        for key in self._columns:
            self._values[key].append(columns[key])
        self.frames += length

    def _table(self, columns: dict[str, np.ndarray]) -> pa.Table:
        arrays = []
        for field in self._schema:
            values = np.ascontiguousarray(columns[field.name])
            if pa.types.is_fixed_size_list(field.type):
                arrays.append(pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), field.type.list_size))
            else:
                arrays.append(pa.array(values))
        return pa.Table.from_arrays(arrays, schema=self._schema)

    def close(self) -> None:
        self._data.close()
        for video in self._videos.values():
            video.close()

    def write_metadata(self) -> None:
        """info.json, stats.json (over all rows and frames), tasks.parquet and the episodes table."""
        info = {
            "codebase_version": CODEBASE_VERSION, "robot_type": ROBOT_TYPE,
            "total_episodes": len(self._episodes), "total_frames": self.frames, "total_tasks": 1,
            "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": self.data_file_mb,
            "video_files_size_in_mb": self.video_file_mb,
            "fps": self.fps, "splits": {"train": f"0:{len(self._episodes)}"},
            "data_path": DATA_PATH, "video_path": VIDEO_PATH if self.cameras else None, "features": self.features,
        }
        stats = {key: _stats(np.concatenate(values)) for key, values in self._values.items()}
        stats |= {image_feature(camera): _image_stats(histogram, self.frames)
                  for camera, histogram in self._histograms.items()}
        meta = self.root / "meta"
        (meta / "episodes" / "chunk-000").mkdir(parents=True)
        (meta / "info.json").write_text(json.dumps(info, indent=4))
        (meta / "stats.json").write_text(json.dumps(_as_lists(stats), indent=4))
        pq.write_table(_tasks_table(self.task), meta / "tasks.parquet")
        pq.write_table(pa.Table.from_pylist(self._episodes), self.root / EPISODES_PATH)


def _size(path: Path) -> int:
    """Bytes on disk; 0 before ffmpeg has created the file it is encoding into."""
    try:
        return path.stat().st_size
    except FileNotFoundError:
        return 0


def _arrow_field(key: str, feature: dict) -> pa.Field:
    """Scalars as columns of their dtype, vectors as fixed-size lists (as LeRobot's `datasets` features read them)."""
    kind = getattr(pa, _ARROW_TYPES[feature["dtype"]])()
    size = feature["shape"][0]
    return pa.field(key, kind if feature["shape"] == [1] else pa.list_(kind, size))


def _tasks_table(task: str) -> pa.Table:
    """tasks.parquet as pandas writes a frame indexed by task: LeRobot reads it with `pd.read_parquet`."""
    columns = [("task", "unicode", "object"), ("task_index", "int64", "int64")]
    pandas = {"index_columns": ["task"], "column_indexes": [],
              "columns": [{"name": name, "field_name": name, "pandas_type": kind, "numpy_type": numpy,
                           "metadata": None} for name, kind, numpy in columns]}
    table = pa.table({"task": pa.array([task]), "task_index": pa.array([0], pa.int64())})
    return table.replace_schema_metadata({"pandas": json.dumps(pandas)})


def _open_video(path: Path, fps: int) -> Any:
    """An H.264 writer of (H, W, 3) uint8 frames at `fps`: yuv444p, crf 0, a keyframe every GOP frames."""
    return imageio.get_writer(
        path, fps=fps, codec="libx264", pixelformat=PIX_FMT, quality=None, macro_block_size=1,
        ffmpeg_log_level="error", output_params=["-crf", str(CRF), "-g", str(GOP), "-flush_packets", "1"],
    )
