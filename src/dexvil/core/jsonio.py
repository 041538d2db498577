"""The JSON files dexvil writes: written whole or not at all, read with one sentence for a file that no longer
parses."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from dexvil.core.errors import CorruptFileError


def write_json(path: Path, value: Any, *, indent: int = 2, sort_keys: bool = False) -> Path:
    """Write `value` to `path` through a temporary file and a rename, so that a kill mid-write leaves the old file
    (or none), never a truncated one; its folder is made if missing; `sort_keys` sorts every object's keys,
    nested ones too."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(json.dumps(value, indent=indent, sort_keys=sort_keys) + "\n")
    os.replace(partial, path)
    return path


def read_json(path: Path, fix: str) -> Any:
    """The JSON value in `path`; a truncated or edited file is a `CorruptFileError` that says `fix`."""
    try:
        return json.loads(Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise CorruptFileError(f"{path} is not valid JSON ({error}): {fix}.") from None


def read_json_lines(path: Path, fix: str) -> list[Any]:
    """One JSON value per non-empty line of `path` ([] when it does not exist yet)."""
    path = Path(path)
    if not path.is_file():
        return []
    values = []
    for number, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        if line.strip():
            try:
                values.append(json.loads(line))
            except json.JSONDecodeError as error:
                raise CorruptFileError(f"{path} line {number} is not valid JSON ({error}): {fix}.") from None
    return values
