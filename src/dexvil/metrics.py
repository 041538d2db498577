"""A run's metrics: one JSON line per record, mirrored as TensorBoard scalars.

`metrics.jsonl` (one line per epoch or PPO iteration) and `dagger.jsonl` (one
per round) stay the files dexvil reads back; every numeric value of a record is
also written under `RUN/tensorboard/` (tag `<prefix><key>`, x-axis `step_key`),
so `tensorboard --logdir runs/` shows every run, resumed ones included (a
resumed run appends a new event file beside the old).
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

METRICS = "metrics.jsonl"
"""One record per epoch (BC) or PPO iteration (visual RL)."""
DAGGER_ROUNDS = "dagger.jsonl"
"""One record per DAgger round."""
TENSORBOARD = "tensorboard"


class MetricsLog:
    """Appends records to `RUN/<name>` and their numbers to TensorBoard, durable per record."""

    def __init__(self, run: Path, name: str = METRICS, step_key: str = "samples", prefix: str = "") -> None:
        from torch.utils.tensorboard import SummaryWriter  # loads TensorBoard's writer only where a run logs

        self.path = Path(run) / name
        self.step_key = step_key
        self.prefix = prefix
        self._writer = SummaryWriter(log_dir=str(Path(run) / TENSORBOARD))

    def append(self, record: dict[str, Any]) -> None:
        with self.path.open("a") as file:
            file.write(json.dumps(record) + "\n")
        step = int(record[self.step_key])
        for key, value in record.items():
            if key != self.step_key and _is_number(value):
                self._writer.add_scalar(self.prefix + key, value, step)
        if record.get("success_ci95"):
            for bound, value in zip(("low", "high"), record["success_ci95"]):
                self._writer.add_scalar(f"{self.prefix}success_ci95_{bound}", value, step)
        self._writer.flush()

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> MetricsLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_metrics(path: Path) -> list[dict[str, Any]]:
    """Every record of a JSON-lines metrics file ([] when it does not exist yet)."""
    path = Path(path)
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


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
