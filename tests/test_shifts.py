"""dexvil.core.shifts: a shift is a function of (factor, level, episode seed) that changes the picture, never
the physics; factors combine, each as it is alone; bad names get a clear error."""

import numpy as np
import pytest

from dexvil.core.shifts import FACTORS, MAGNITUDES, parse_factors
from dexvil.sim.env import make_env

SIZE = 32


def _first_frame(task, seed, **shift):
    env = make_env(task, size=SIZE, frames=1, **shift)
    try:
        obs, info = env.reset(seed=seed)
        return obs["rgb"][-1], info["state"]
    finally:
        env.close()


@pytest.mark.parametrize("factor", FACTORS)
def test_each_factor_changes_the_picture_by_its_seed_and_not_the_physics(factor):
    clean, state = _first_frame("door", 3)
    for level in ("easy", "hard"):
        shifted, shifted_state = _first_frame("door", 3, shift=(factor,), shift_level=level)
        again, _ = _first_frame("door", 3, shift=(factor,), shift_level=level)
        other, _ = _first_frame("door", 4, shift=(factor,), shift_level=level)
        clean_other, _ = _first_frame("door", 4)
        assert np.array_equal(shifted, again), "the same seed gives the same picture"
        assert not np.array_equal(shifted, clean), f"{factor} {level} changes the picture"
        assert not np.array_equal(shifted - clean, other - clean_other), "another seed, another shift"
        assert np.array_equal(shifted_state, state), "the expert's compact state is the unshifted one"


def test_a_shifted_episode_steps_exactly_like_the_clean_one():
    clean = make_env("relocate", size=SIZE, frames=1)
    shifted = make_env("relocate", size=SIZE, frames=1, shift=FACTORS, shift_level="hard")
    try:
        clean.reset(seed=11)
        shifted.reset(seed=11)
        actions = np.random.default_rng(0).uniform(-1, 1, (15, clean.action_space.shape[0]))
        for action in actions:
            a, b = clean.step(action), shifted.step(action)
            assert np.array_equal(a[4]["state"], b[4]["state"]) and np.array_equal(a[0]["touch"], b[0]["touch"])
            assert np.array_equal(a[0]["proprio"], b[0]["proprio"]) and a[1] == b[1]
        shifted.reset(seed=11)
        first = shifted.render_frame()
        shifted.reset(seed=12)
        shifted.reset(seed=11)
        assert np.array_equal(shifted.render_frame(), first), "each reset draws the scene anew from its seed"
    finally:
        clean.close()
        shifted.close()


def test_factors_combine_each_as_it_is_alone():
    env = make_env("pen", size=SIZE, frames=1, shift=("lighting", "fov"), shift_level="hard")
    alone = make_env("pen", size=SIZE, frames=1, shift=("fov",), shift_level="hard")
    try:
        env.reset(seed=7)
        alone.reset(seed=7)
        assert np.array_equal(env.model.cam_fovy, alone.model.cam_fovy)
        assert not np.array_equal(env.model.light_pos, alone.model.light_pos)
    finally:
        env.close()
        alone.close()


def test_every_factor_has_both_levels_and_names_are_checked():
    assert {(factor, level) for factor in FACTORS for level in ("easy", "hard")} == set(MAGNITUDES)
    assert parse_factors("lighting, fov") == ("lighting", "fov") and parse_factors("all") == FACTORS
    with pytest.raises(ValueError, match=r"^Unknown shift factor 'fog': choose one of lighting, camera_pose"):
        parse_factors("lighting,fog")
    with pytest.raises(ValueError, match=r"^Unknown shift level 'medium': choose one of easy, hard\.$"):
        make_env("door", size=SIZE, shift=("fov",), shift_level="medium")


def test_eval_under_a_shift_from_the_cli(door_dataset, tmp_path, capsys):
    import json

    from dexvil.cli.commands import main

    run = tmp_path / "bc"
    assert main(["train", "bc", "--dataset", str(door_dataset), "--out", str(run), "--epochs", "1",
                 "--batch-size", "32", "--workers", "1"]) == 0
    capsys.readouterr()
    assert main(["eval", str(run), "--episodes", "1", "--shift", "table_color,fov", "--level", "hard", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["shift"] == {"factors": ["table_color", "fov"], "level": "hard"} and report["seeds"] == [10000, 10000]
    assert (run / "eval_seed10000_n1_table_color+fov-hard.json").is_file()
    assert main(["eval", str(run), "--episodes", "1", "--shift", "fog"]) == 2
    assert "Unknown shift factor 'fog': choose one of lighting" in capsys.readouterr().err


def test_domain_randomised_collection_and_dagger_rollouts_change_the_frames_not_the_labels(tmp_path):
    import h5py

    from dexvil.cli.commands import main
    from dexvil.data.metrics import METRICS, last_record, read_rounds
    from dexvil.experiments.plots import plot_dagger_curve

    def demo(path, *extra):
        with h5py.File(path) as file:
            group = file["data/demo_0"]
            return group["obs/vil_camera_image"][()], group["actions"][()]

    common = ["--task", "door", "--episodes", "1", "--size", "32", "--workers", "1"]
    assert main(["collect", *common, "--out", str(tmp_path / "clean.hdf5")]) == 0
    assert main(["collect", *common, "--out", str(tmp_path / "shifted.hdf5"), "--randomize", "table_color,lighting",
                 "--randomize-level", "hard"]) == 0
    (clean_frames, clean_actions), (frames, actions) = demo(tmp_path / "clean.hdf5"), demo(tmp_path / "shifted.hdf5")
    assert np.array_equal(actions, clean_actions), "the expert reads the state: the same labels"
    assert not np.array_equal(frames, clean_frames)
    with h5py.File(tmp_path / "shifted.hdf5") as file:
        assert "table_color,lighting" in file["data"].attrs["collection"]
    dagger = ["train", "dagger", "--task", "door", "--size", "32", "--rounds", "1", "--episodes-per-round", "1",
              "--epochs-per-round", "1", "--batch-size", "32", "--eval-episodes", "0", "--workers", "1"]
    assert main([*dagger, "--out", str(tmp_path / "dagger"), "--randomize", "table_color,lighting",
                 "--randomize-level", "hard", "--eval-episodes", "1", "--eval-shift", "table_color,lighting"]) == 0
    dagger_frames, dagger_actions = demo(tmp_path / "dagger" / "data.hdf5")
    assert np.array_equal(dagger_frames, frames) and np.array_equal(dagger_actions, actions), "round 0: the expert's"
    (round_0,) = read_rounds(tmp_path / "dagger")
    assert round_0.success_rate is not None and round_0.shifted_success_rate is not None, "clean, and on its shifts"
    assert "shifted_success_ci95" in last_record(tmp_path / "dagger" / METRICS)
    assert plot_dagger_curve(tmp_path / "dagger").is_file()
    assert main([*dagger, "--out", str(tmp_path / "bad"), "--eval-shift", "fog"]) == 2
    assert not (tmp_path / "bad").exists()
    assert main(["collect", *common, "--out", str(tmp_path / "bad.hdf5"), "--randomize", "fog"]) == 2
    assert not (tmp_path / "bad.hdf5").exists()
