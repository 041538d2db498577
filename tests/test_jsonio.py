"""The JSON files dexvil writes are replaced whole, and read back with one sentence when they are not JSON."""

import json

import pytest

from dexvil.core.errors import CorruptFileError
from dexvil.core.jsonio import read_json, write_json


def test_write_json_replaces_the_file_through_a_rename_and_ignores_a_stale_partial_one(tmp_path):
    path = tmp_path / "result.json"
    path.write_text('{"old": true}\n')
    before = path.stat().st_ino
    (tmp_path / ".result.json.partial").write_text('{"half')  # left by a write that was killed
    assert write_json(path, {"success_rate": 0.5, "seeds": [1, 2]}) == path
    assert json.loads(path.read_text()) == {"success_rate": 0.5, "seeds": [1, 2]}
    assert path.stat().st_ino != before, "a new file renamed over the old one, not the old one rewritten in place"
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]


def test_read_json_names_the_file_and_the_fix(tmp_path):
    path = tmp_path / "config.json"
    path.write_text('{"format": "dexvil-run-v1",')
    with pytest.raises(CorruptFileError, match=f"{path} is not valid JSON .*: restore it."):
        read_json(path, "restore it")
