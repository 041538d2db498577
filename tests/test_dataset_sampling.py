"""`DemoDataset` and the samplers on a real HDF5 file whose every value says where it came from.

The file is written by dexvil's own `DemoWriter` (episodes 0, 1, 2 train and 9 valid, of 4, 2, 5 and 3 steps);
a frame's pixels, a step's proprioception and action encode (episode, step), so each sample can be checked
exactly: stacks clamped at episode starts, splits, touch modes, statistics over the train split only.
"""

import h5py
import numpy as np
import pytest
import torch

from dexvil.core.choices import Sampler, TouchMode, names
from dexvil.data.dataset import (
    DemoDataset,
    check_sampler,
    frame_stack_indices,
    sample_order,
    window_order,
)
from dexvil.data.episode import Episode
from dexvil.data.hdf5 import DatasetError, DemoWriter, write_stats
from dexvil.data.inspect import inspect_dataset

LENGTHS = {0: 4, 1: 2, 2: 5, 9: 3}
ENV_ARGS = {"task": "door", "cameras": ["vil_camera", "fixed"], "size": 4, "quality": "fast", "horizon": 200,
            "touch": "raw"}


def _episode(index: int, length: int) -> Episode:
    steps = np.arange(length)
    code = 10 * index + steps  # (episode, step)
    frames = np.broadcast_to(code[:, None, None, None], (length, 4, 4, 3)).astype(np.uint8)
    touch = np.zeros((length, 21), np.float32)
    touch[:, 0] = 0.5 * (steps % 2)  # 0 or 0.5: binary 0 or 1
    touch[:, 1] = 2.0
    touch[:, 2] = -1.0  # never a contact
    return Episode(
        seed=index, actions=np.stack([code, -code], 1).astype(np.float32),
        executed_actions=np.zeros((length, 2), np.float32), states=np.zeros((length, 3)),
        images={"vil_camera": frames, "fixed": (frames + 100).astype(np.uint8)},
        proprio=np.stack([code, code * code, np.full(length, 7.0)], 1).astype(np.float32), touch=touch,
        expert_state=np.zeros((length, 5), np.float32), rewards=np.zeros(length), dones=np.zeros(length, bool),
        success=np.zeros(length, bool), episode_success=False, goal_achieved_steps=0,
    )


def _write(path, lengths=LENGTHS):
    with DemoWriter(path, ENV_ARGS, compression="none") as writer:
        for index, length in lengths.items():
            writer.write(index, _episode(index, length))
    return path


@pytest.fixture
def coded(tmp_path):
    return _write(tmp_path / "coded.hdf5")


def _codes(split):
    return {"train": [(e, t) for e in (0, 1, 2) for t in range(LENGTHS[e])],
            "valid": [(9, t) for t in range(3)],
            "all": [(e, t) for e in (0, 1, 2, 9) for t in range(LENGTHS[e])]}[split]


@pytest.mark.parametrize("split", ["train", "valid", "all"])
@pytest.mark.parametrize("frames", [1, 2, 3])
def test_every_sample_is_its_own_step_with_frames_clamped_at_the_episode_start(coded, split, frames):
    data = DemoDataset(coded, frames=frames, split=split)
    codes = _codes(split)
    assert len(data) == len(codes) and data.frames == frames and data.camera == "vil_camera"
    assert data.episode_lengths == [LENGTHS[e] for e in dict.fromkeys(e for e, _ in codes)]
    for i, (episode, step) in enumerate(codes):
        sample = data[i]
        stack = [10 * episode + max(0, step - k) for k in range(frames - 1, -1, -1)]
        assert sample["rgb"].shape == (frames, 4, 4, 3) and sample["rgb"].dtype == torch.uint8
        assert sample["rgb"][:, 0, 0, 0].tolist() == stack
        code = 10 * episode + step
        assert sample["action"].tolist() == [code, -code] and sample["action"].dtype == torch.float32
        assert sample["proprio"].tolist() == [code, code * code, 7.0]
        assert sample["touch"][:3].tolist() == [float(step % 2), 1.0, 0.0] and sample["touch"].shape == (21,)
        assert sample["touch"].dtype == sample["proprio"].dtype == torch.float32


def test_other_camera_raw_touch_and_no_touch(coded):
    fixed = DemoDataset(coded, frames=2, split="all", camera="fixed", touch="raw")
    assert fixed.camera == "fixed" and fixed.touch_mode == "raw"
    assert fixed[5]["rgb"][:, 0, 0, 0].tolist() == [110, 111]  # episode 1, step 1
    assert fixed[5]["touch"][:3].tolist() == [0.5, 2.0, -1.0]
    off = DemoDataset(coded, touch="off")
    assert set(off[0]) == {"rgb", "proprio", "action"} and off.touch_mode == "off"
    assert set(off.batch(torch.tensor([0, 1]))) == {"rgb", "proprio", "action"}
    default = DemoDataset(coded)
    assert (default.touch_mode, default.frames, default.device) == ("binary", 3, torch.device("cpu"))


@pytest.mark.parametrize("device", ["meta", torch.device("meta"), "cpu"])
def test_every_tensor_lives_on_the_asked_device(coded, device):
    """The meta device (shapes only) stands in for an accelerator: nothing may stay on the CPU.

    (frame_batch is left out: torch.unique has no meta kernel.)"""
    data = DemoDataset(coded, frames=2, device=device)
    assert data.device == torch.device(device)
    assert data._episode.device == data._stack.device == torch.device(device)
    indices = torch.tensor([0, 5])
    for batch in (data.batch(indices), data[3]):
        for key, value in batch.items():
            assert value.device == torch.device(device), key
    assert data.batch(indices)["rgb"].shape == (2, 2, 4, 4, 3)


def test_statistics_are_the_train_splits_and_stored_in_the_file(coded):
    data = DemoDataset(coded, split="valid")
    train = np.array(_codes("train"))
    codes = 10.0 * train[:, 0] + train[:, 1]
    proprio = np.stack([codes, codes**2, np.full(len(codes), 7.0)], 1)
    np.testing.assert_allclose(data.stats["proprio_mean"], proprio.mean(0), rtol=1e-6)
    np.testing.assert_allclose(data.stats["proprio_std"], proprio.std(0), rtol=1e-6)
    np.testing.assert_allclose(data.stats["action_mean"], [codes.mean(), -codes.mean()], rtol=1e-6)
    with h5py.File(coded) as file:
        assert file["stats"].attrs["demos"] == '["demo_0", "demo_1", "demo_2"]'
        np.testing.assert_array_equal(file["stats/action_std"][()], data.stats["action_std"])
    # Stored statistics of the same demos are read back, not recomputed.
    with h5py.File(coded, "a") as file:
        write_stats(file, {**data.stats, "action_mean": np.float32([1.5, 2.5])}, ["demo_0", "demo_1", "demo_2"])
    assert DemoDataset(coded, split="all").stats["action_mean"].tolist() == [1.5, 2.5]


def test_statistics_missing_from_the_file_are_computed_and_stored(coded):
    with h5py.File(coded, "a") as file:
        del file["stats"]
    data = DemoDataset(coded, split="all")
    with h5py.File(coded) as file:
        assert file["stats"].attrs["demos"] == '["demo_0", "demo_1", "demo_2"]'
        stored = {name: file["stats"][name][()] for name in file["stats"]}
    assert stored.keys() == data.stats.keys() == {"proprio_mean", "proprio_std", "action_mean", "action_std"}
    for name, value in stored.items():
        np.testing.assert_array_equal(value, data.stats[name])


def test_statistics_of_a_file_without_a_train_split_are_its_own(tmp_path):
    path = _write(tmp_path / "valid-only.hdf5", {9: 3, 19: 2})
    data = DemoDataset(path, split="all")
    codes = np.array([90, 91, 92, 190, 191], float)
    np.testing.assert_allclose(data.stats["action_mean"], [codes.mean(), -codes.mean()], rtol=1e-6)
    with pytest.raises(DatasetError, match=r"has no 'train' episodes \(episode i is validation when i % 10 == 9\): "
                                           r"collect more episodes or use split='all'\.$"):
        DemoDataset(path)


def test_close_counts_an_episode_a_ctrl_c_left_on_disk_and_drops_a_half_written_one(tmp_path):
    path = tmp_path / "cut.hdf5"
    writer = DemoWriter(path, ENV_ARGS, compression="none")
    writer.write(0, _episode(0, 4))
    writer._write(1, _episode(1, 2))  # a Ctrl-C inside write() after the episode is complete, before the bookkeeping
    writer._file["data"].create_group("demo_2").create_dataset("actions", data=np.zeros((5, 2)))  # one cut mid-write
    assert writer.done_indices() == {0}
    writer.close()
    assert writer.done_indices() == {0, 1}, "what the interrupted-message counts"
    info = inspect_dataset(path)
    assert (info.episodes, info.train_episodes, info.broken) == (2, 2, {})
    with h5py.File(path) as file:
        assert int(file["data"].attrs["total"]) == 6
    train = DemoDataset(path, frames=1, split="train")
    assert [train[i]["action"][0].item() for i in range(len(train))] == [0, 1, 2, 3, 10, 11], "(episode, step) codes"


def test_refusals_name_the_problem(coded, tmp_path):
    with pytest.raises(ValueError, match=r"^Unknown touch mode 'analog': choose one of binary, raw, off\.$"):
        DemoDataset(coded, touch="analog")
    with pytest.raises(DatasetError, match=r"has no 'view_1' images: it holds vil_camera, fixed\.$"):
        DemoDataset(coded, camera="view_1")
    assert names(TouchMode) == ("binary", "raw", "off") and names(Sampler) == ("windows", "iid")
    broken = _write(tmp_path / "broken.hdf5")
    with h5py.File(broken, "a") as file:
        del file["data/demo_1/obs/proprio"]
        file["data/demo_1/obs/proprio"] = np.zeros((2, 4), np.float32)  # one column too many
    with pytest.raises(DatasetError, match=r"episode demo_1 is unreadable \(obs/proprio: .*\); `dexvil dataset info` "
                                           r"lists the broken episodes\.$"):
        DemoDataset(broken)


def test_batches_and_frame_batches(coded):
    data = DemoDataset(coded, frames=3, split="train")
    indices = torch.tensor([1, 5, 0, 10])  # (0, 1), (1, 1), (0, 0), (2, 4)
    batch = data.batch(indices)
    assert batch["rgb"].shape == (4, 3, 4, 4, 3)
    assert batch["rgb"][:, :, 0, 0, 0].tolist() == [[0, 0, 1], [10, 10, 11], [0, 0, 0], [22, 23, 24]]
    assert batch["action"][:, 0].tolist() == [1, 11, 0, 24]
    shared = data.frame_batch(indices)
    assert shared["frames"][:, 0, 0, 0].tolist() == [0, 1, 10, 11, 22, 23, 24]
    assert shared["frame_episodes"].tolist() == [0, 0, 1, 1, 2, 2, 2]
    assert shared["stacks"].tolist() == [[0, 0, 1], [2, 2, 3], [0, 0, 0], [4, 5, 6]]
    assert torch.equal(shared["frames"][shared["stacks"]], batch["rgb"])
    assert torch.equal(shared["action"], batch["action"]) and torch.equal(shared["touch"], batch["touch"])
    assert set(shared) == {"frames", "stacks", "frame_episodes", "proprio", "touch", "action"}


def test_frame_stack_indices_need_a_frame():
    assert frame_stack_indices([2, 3], 2).tolist() == [[0, 0], [0, 1], [2, 2], [2, 3], [3, 4]]
    assert frame_stack_indices([1], 4).tolist() == [[0, 0, 0, 0]]
    with pytest.raises(ValueError, match="^A frame stack needs at least 1 frame, got 0\\.$"):
        frame_stack_indices([3], 0)


def _segments(order, lengths):
    """The order's maximal runs of consecutive samples of one episode (a run of window_order, or several)."""
    episode = np.repeat(np.arange(len(lengths)), lengths)[order]
    return np.split(order, np.flatnonzero((np.diff(order) != 1) | (np.diff(episode) != 0)) + 1)


@pytest.mark.parametrize("window", [1, 3, 5])
def test_window_order_cuts_each_episode_every_window_steps_at_a_random_phase(window):
    lengths = [7, 5, 9, 6]
    starts = np.cumsum([0, *lengths[:-1]])
    residues = set()
    for seed in range(12):
        order = window_order(lengths, window, torch.Generator().manual_seed(seed)).numpy()
        assert sorted(order.tolist()) == list(range(sum(lengths)))
        for start, length in zip(starts, lengths):
            cuts = {int(run[0] - start) for run in _segments(order, lengths) if start <= run[0] < start + length}
            assert 0 in cuts
            phase = {cut % window for cut in cuts - {0}}
            assert len(phase) <= 1, "an episode is cut every `window` steps from one phase"
            residues |= phase
    assert residues == set(range(window)), "every phase occurs"


def test_window_order_matches_its_seed_and_shuffles_runs():
    lengths = [6, 6]
    first = window_order(lengths, 2, torch.Generator().manual_seed(3))
    assert torch.equal(first, window_order(lengths, 2, torch.Generator().manual_seed(3)))
    orders = {tuple(window_order(lengths, 2, torch.Generator().manual_seed(s)).tolist()) for s in range(20)}
    assert len(orders) > 10
    starts = {tuple(window_order(lengths, 2, torch.Generator().manual_seed(s))[:1].tolist()) for s in range(20)}
    assert len(starts) > 3, "the runs are shuffled, not in file order"


def test_sample_order_is_the_generators(coded):
    data = DemoDataset(coded, split="all")
    iid = sample_order(data, "iid", 99, torch.Generator().manual_seed(5))
    assert torch.equal(iid, torch.randperm(len(data), generator=torch.Generator().manual_seed(5)))
    windows = sample_order(data, "windows", 2, torch.Generator().manual_seed(5))
    assert torch.equal(windows, window_order(data.episode_lengths, 2, torch.Generator().manual_seed(5)))
    with pytest.raises(DatasetError, match=rf"^The window of 3 steps is longer than {coded}'s shortest episode "):
        sample_order(data, "windows", 3, torch.Generator())


def test_check_sampler_bounds(coded):
    lengths = [4, 2, 5]
    check_sampler("windows", 2, lengths, coded)  # the shortest episode's length is allowed
    check_sampler("windows", 1, lengths, coded)
    check_sampler("iid", 50, lengths, coded)
    check_sampler("windows", 3, [], coded)  # no episodes: the dataset's own error says so
    with pytest.raises(DatasetError, match=rf"^The window of 3 steps is longer than {coded}'s shortest episode "
                                           r"\(2 steps\): choose --window 2 or less, or --sampler iid\.$"):
        check_sampler("windows", 3, lengths, coded)
    for sampler in ("windows", "iid"):
        with pytest.raises(ValueError, match=r"^The sampler's window must be at least 1 step, got --window 0\.$"):
            check_sampler(sampler, 0, lengths, coded)
    with pytest.raises(ValueError, match=r"^Unknown sampler 'random': choose one of windows, iid\.$"):
        check_sampler("random", 2, lengths, coded)
