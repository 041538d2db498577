"""Dataset exporters, by name: `dexvil dataset export --format NAME` writes a dexvil HDF5 dataset in another
library's format. An exporter is `export(dataset, out, cameras, progress) -> report` (the report's
`describe()` is the line the command prints), registered with one line, its module imported on first use:

    register_exporter("my-format", "my_package.my_module:export_my_format", summary="…")
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from dexvil.core.registry import Registry, resolve


class ExportReport(Protocol):
    def describe(self) -> str: ...


@dataclass(frozen=True)
class Exporter:
    """A registered export format."""

    name: str
    export: str | Callable[..., ExportReport]
    """export(dataset: Path, out: Path, cameras: tuple[str, ...] | None, progress: bool) -> ExportReport (or
    "module:function")"""
    summary: str = ""

    def __call__(self, dataset: Path, out: Path, *, cameras: tuple[str, ...] | None = None,
                 progress: bool = True) -> Any:
        return resolve(self.export)(Path(dataset), Path(out), cameras, progress)


EXPORTERS: Registry[Exporter] = Registry("export format")


def register_exporter(name: str, export: str | Callable[..., ExportReport], *, summary: str = "") -> Exporter:
    """Make `name` a format of `dexvil dataset export --format` and of `export_dataset`."""
    return EXPORTERS.register(name, Exporter(name, export, summary))


def exporter_names() -> tuple[str, ...]:
    return EXPORTERS.names()


def export_dataset(dataset: Path, fmt: str, out: Path, *, cameras: tuple[str, ...] | None = None,
                   progress: bool = True) -> Any:
    """Write `dataset` as `fmt` into the new folder or file `out`."""
    return EXPORTERS.get(fmt)(dataset, out, cameras=cameras, progress=progress)


register_exporter("lerobot", "dexvil.export.lerobot:export_lerobot",
                  summary="a LeRobotDataset v3.0 folder (parquet rows, one MP4 per camera, meta/)")
