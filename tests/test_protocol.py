"""dexvil.core.protocol: three disjoint seed ranges, refused where a choice would read a test seed, and every
committed result checked against them (no file but a final evaluation names a test seed; a final evaluation names only
test seeds)."""

import json
from pathlib import Path

import pytest

from dexvil.algos import check_seeds, compose
from dexvil.algos.configs import DaggerConfig
from dexvil.core.config import PolicyOptions, TrainConfig
from dexvil.core.errors import ConfigError
from dexvil.core.protocol import (
    SPLITS,
    TEST,
    TEST_EPISODES,
    TRAIN,
    VALIDATION,
    VALIDATION_FINAL_SEED,
    split_of,
)
from dexvil.jobs.collect import CollectConfig, collect

ROOT = Path(__file__).resolve().parents[1]
FINAL_EVALUATIONS = ("test_episodes.json",)
"""Files that are a final evaluation on the test seeds as a whole (beside each result.json); the experts' own
rollouts on the same episodes and the final students under visual shift live under a sweep's `experts/` and
`robustness/` folders."""
FINAL_FOLDERS = ("experts", "robustness")


def test_the_ranges_are_disjoint_and_ordered():
    for before, after in zip(SPLITS, SPLITS[1:]):
        assert before.stop <= after.first
    assert TRAIN.first == 0 and VALIDATION_FINAL_SEED in VALIDATION and 10_000 in VALIDATION
    assert TEST.holds(TEST.first, TEST_EPISODES) and not VALIDATION.holds(1_999_990, 20)
    assert [split_of(0, 10), split_of(10_000, 50), split_of(TEST.first, 500), split_of(9_990, 20)] == [
        "train", "validation", "test", "none"]


def test_a_choice_cannot_read_test_seeds_and_collection_stays_in_training_seeds(tmp_path):
    run = compose("dagger", DaggerConfig(task="door", rounds=2, episodes_per_round=2, size=32), PolicyOptions(),
                  TrainConfig(eval_seed=TEST.first, eval_episodes=5))
    with pytest.raises(ConfigError, match=r"^The per-round evaluation would read seeds 2000000-2000004, outside the "
                                          r"validation range 10000-1999999"):
        check_seeds(run)
    rollouts = compose("dagger", DaggerConfig(task="door", rounds=3, episodes_per_round=5, size=32, episode_seed=9_990),
                       PolicyOptions(), TrainConfig())
    with pytest.raises(ConfigError, match=r"^DAgger's rollouts would read seeds 9990-10004, outside the train range"):
        check_seeds(rollouts)
    with pytest.raises(ConfigError, match="The collection would read seeds 10000-10001, outside the train range"):
        collect(CollectConfig(task="door", episodes=2, out=tmp_path / "d.hdf5", size=32, seed=10_000), progress=False)
    assert not (tmp_path / "d.hdf5").exists(), "refused before anything is written"


def _seeds(value, key=None):
    """Every (key, seed) a JSON value names: `seed`/`eval_seed` integers, `seeds` [first, last] ranges."""
    if isinstance(value, dict):
        for name, item in value.items():
            if name in ("seed", "eval_seed") and isinstance(item, int):
                yield name, item, item
            elif name == "seeds" and isinstance(item, list) and len(item) == 2 and all(isinstance(s, int) for s in item):
                yield name, item[0], item[1]
            elif name != "provenance":  # a result's record of the ranges themselves
                yield from _seeds(item, name)
    elif isinstance(value, list):
        for item in value:
            yield from _seeds(item, key)


def _committed_json():
    for path in sorted((ROOT / "docs").rglob("*.json*")):
        lines = path.read_text().splitlines() if path.suffix == ".jsonl" else [path.read_text()]
        yield path, [json.loads(line) for line in lines if line.strip()]


def _touches_test(first, last):
    return first <= TEST.stop - 1 and last >= TEST.first


def test_no_committed_file_but_a_final_evaluation_names_a_test_seed():
    checked = 0
    for path, values in _committed_json():
        final = path.name in FINAL_EVALUATIONS or any(part in FINAL_FOLDERS for part in path.relative_to(ROOT).parts)
        for value in values:
            if path.name == "result.json":
                value = {key: item for key, item in value.items() if key != "test"}  # its final evaluation
            for key, first, last in _seeds(value):
                checked += 1
                if not final:
                    assert not _touches_test(first, last), f"{path}: {key} {first}-{last} reads the test seeds"
                if key == "eval_seed":
                    assert first in VALIDATION, f"{path}: per-round evaluation from seed {first}, not validation"
    assert checked > 1000, "the committed results were read"


def test_every_final_evaluation_is_on_test_seeds_alone():
    for path, (value,) in ((p, v) for p, v in _committed_json() if p.name in ("result.json", *FINAL_EVALUATIONS)):
        if path.name == "result.json" and "test" in value:
            first, last = value["test"]["seeds"]
            assert first == TEST.first and TEST.holds(first, last - first + 1), path
            episodes = json.loads((path.parent / "test_episodes.json").read_text())
            assert len(episodes) == value["test"]["episodes"] == last - first + 1, path
        if path.name in FINAL_EVALUATIONS:
            assert all(episode["seed"] in TEST for episode in value), path


def test_the_scan_finds_seeds_wherever_a_result_names_them():
    value = {"curve": [{"seed": 5}], "seeds": [TEST.first, TEST.first + 9], "eval_seed": 10_000,
             "provenance": {"seed_ranges": {"test": {"first": TEST.first}}, "seed": TEST.first}}
    assert sorted(_seeds(value)) == [("eval_seed", 10_000, 10_000), ("seed", 5, 5),
                                     ("seeds", TEST.first, TEST.first + 9)]
    assert _touches_test(TEST.first - 5, TEST.first) and not _touches_test(100_000, 100_099)
