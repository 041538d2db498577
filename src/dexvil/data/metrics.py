"""A run's metrics: one JSON line per record, optionally mirrored to TensorBoard.

`metrics.jsonl` (one line per epoch or PPO iteration) and `dagger.jsonl` (one
per round) are the files dexvil reads back (plots, resume). With TensorBoard on
(`--log tensorboard`, the `dexvil[tensorboard]` extra), every numeric value of a
record is also a scalar under `RUN/tensorboard/` (tag `<prefix><key>`, x-axis
`step_key`), and each evaluation's video an animated image, so `tensorboard
--logdir runs/` shows every run, resumed ones included (a resumed run appends a
new event file beside the old).
"""

from __future__ import annotations

import io
import json
import math
import shutil
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields, is_dataclass
from pathlib import Path
from typing import Any

import imageio.v2 as imageio
import numpy as np

from dexvil.core.errors import DexvilError
from dexvil.core.jsonio import read_json_lines

METRICS = "metrics.jsonl"
"""One record per epoch (BC) or PPO iteration (visual RL)."""
DAGGER_ROUNDS = "dagger.jsonl"
"""One record per DAgger round."""
TENSORBOARD = "tensorboard"


@dataclass(frozen=True)
class RoundRecord:
    """One line of dagger.jsonl: a finished DAgger round."""

    round: int
    beta: float
    """P(expert acts) per step in this round's rollouts."""
    trajectories: int
    """Trajectories in the aggregated dataset after this round."""
    next_episode: int
    """Index of the first episode the next round collects."""
    epochs: int
    steps: int
    train_loss: float | None
    success_rate: float | None
    success_ci95: tuple[float, float] | None
    wall_seconds: float
    """Since the run started (resumed runs included)."""
    shifted_success_rate: float | None = None
    """The round's evaluation under the run's --eval-shift, when it has one."""

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> RoundRecord:
        known = {field.name for field in fields(cls)}
        record = {key: value for key, value in values.items() if key in known}
        ci = record.get("success_ci95")
        return cls(**{**record, "success_ci95": None if ci is None else tuple(ci)})


class MetricsLog:
    """Appends records to `RUN/<name>` (and to TensorBoard when asked), durable per record."""

    def __init__(self, run: Path, name: str = METRICS, step_key: str = "samples", prefix: str = "",
                 tensorboard: bool = False) -> None:
        self.path = Path(run) / name
        self.step_key = step_key
        self.prefix = prefix
        self._writer = _summary_writer(Path(run) / TENSORBOARD) if tensorboard else None

    def append(self, record: dict[str, Any] | RoundRecord) -> None:
        record = asdict(record) if is_dataclass(record) else record
        with self.path.open("a") as file:
            file.write(json.dumps(record) + "\n")
        if self._writer is None:
            return
        step = int(record[self.step_key])
        for key, value in record.items():
            if key != self.step_key and _is_number(value):
                self._writer.add_scalar(self.prefix + key, value, step)
        if record.get("success_ci95"):
            for bound, value in zip(("low", "high"), record["success_ci95"]):
                self._writer.add_scalar(f"{self.prefix}success_ci95_{bound}", value, step)
        self._writer.flush()

    @property
    def wants_video(self) -> bool:
        return self._writer is not None

    def add_video(self, tag: str, frames: Sequence[np.ndarray], step: int, fps: int = 25) -> None:
        """An evaluation video, as an animated GIF image summary (what TensorBoard's video panel shows).

        Encoded here with imageio rather than `SummaryWriter.add_video`, which needs moviepy 1.x.
        """
        if self._writer is None or not len(frames):
            return
        from tensorboard.compat.proto.summary_pb2 import Summary

        buffer = io.BytesIO()
        imageio.mimwrite(buffer, list(frames), format="GIF", duration=1000 / fps, loop=0)
        height, width = frames[0].shape[:2]
        image = Summary.Image(height=height, width=width, colorspace=3, encoded_image_string=buffer.getvalue())
        self._writer.file_writer.add_summary(Summary(value=[Summary.Value(tag=self.prefix + tag, image=image)]),
                                             step)
        self._writer.flush()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()

    def __enter__(self) -> MetricsLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_metrics(path: Path) -> list[dict[str, Any]]:
    """Every record of a JSON-lines metrics file ([] when it does not exist yet)."""
    return read_json_lines(path, "delete that line (or the file, and train again) to read the run")


def read_rounds(run: Path) -> list[RoundRecord]:
    """A DAgger run's finished rounds ([] before the first)."""
    return [RoundRecord.from_dict(values) for values in read_metrics(Path(run) / DAGGER_ROUNDS)]


def last_record(path: Path) -> dict[str, Any]:
    """The last record of a metrics file ({} before the first)."""
    records = read_metrics(path)
    return records[-1] if records else {}


def clear_metrics(run: Path) -> None:
    """Forget a run's metrics (a run started again from scratch)."""
    (Path(run) / METRICS).unlink(missing_ok=True)
    shutil.rmtree(Path(run) / TENSORBOARD, ignore_errors=True)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _summary_writer(folder: Path) -> Any:
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # torch's writer needs the tensorboard package
        raise DexvilError("--log tensorboard needs TensorBoard: pip install 'dexvil[tensorboard]'.") from None
    return SummaryWriter(log_dir=str(folder))
