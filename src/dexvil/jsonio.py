"""Reading the JSON files dexvil writes, with one sentence for a file that no longer parses."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from dexvil.errors import CorruptFileError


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
