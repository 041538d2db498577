"""Augmentation (`dexvil.networks.augment`): one shift and one colour change per sample, every frame of its stack
alike, however many frames the batch's samples share; the training loop's batches go through it."""

from __future__ import annotations

import torch

from dexvil.networks.augment import augment_batch, color_jitter, random_shift


def _shift_of(shifted: torch.Tensor, frame: torch.Tensor, pad: int) -> list[tuple[int, int]]:
    """Every (dy, dx) within ±pad that turns `frame` into `shifted` (edges replicated)."""
    side = frame.shape[0]
    found = []
    for dy in range(-pad, pad + 1):
        for dx in range(-pad, pad + 1):
            rows, cols = (torch.arange(side) + dy).clamp(0, side - 1), (torch.arange(side) + dx).clamp(0, side - 1)
            if torch.equal(shifted, frame[rows][:, cols]):
                found.append((dy, dx))
    return found


def test_random_shift_moves_each_group_together_within_the_bound():
    frames = torch.randint(0, 256, (6, 16, 16, 3), dtype=torch.uint8, generator=torch.Generator().manual_seed(0))
    groups = torch.tensor([4, 4, 4, 9, 9, 9])
    frames[1] = frames[0]
    seen = set()
    for seed in range(30):
        shifted = random_shift(frames, groups, 4, torch.Generator().manual_seed(seed))
        assert shifted.shape == frames.shape and shifted.dtype == torch.uint8
        assert torch.equal(shifted[0], shifted[1]), "the same shift for every frame of a group"
        shifts = [_shift_of(shifted[i], frames[i], 4) for i in range(6)]
        assert all(len(found) == 1 for found in shifts), "each frame is its original shifted by at most 4 px"
        assert shifts[0] == shifts[2] and shifts[3] == shifts[5], "one shift per group"
        seen |= {found[0] for found in shifts}
    assert len(seen) > 20, "the shifts vary"


def _shared_batch() -> dict[str, torch.Tensor]:
    """Six samples whose 3-frame stacks overlap, as the windows sampler's do: sample i is frames i … i+2."""
    frames = torch.randint(0, 256, (8, 16, 16, 3), dtype=torch.uint8, generator=torch.Generator().manual_seed(1))
    return {"frames": frames, "stacks": torch.arange(6)[:, None] + torch.arange(3)[None], "action": torch.zeros(6, 2)}


def test_shift_gives_every_sample_its_own_shift_even_where_samples_share_frames():
    batch = _shared_batch()
    seen = set()
    for seed in range(10):
        augmented = augment_batch(batch, "shift", torch.Generator().manual_seed(seed))
        stacks = augmented["frames"][augmented["stacks"]]
        assert stacks.shape == (6, 3, 16, 16, 3) and augmented["action"] is batch["action"]
        per_sample = []
        for i in range(6):
            shifts = [_shift_of(stacks[i, k], batch["frames"][i + k], 4) for k in range(3)]
            assert all(len(found) == 1 for found in shifts) and shifts[0] == shifts[1] == shifts[2], \
                "every frame of a sample's stack moves alike"
            per_sample.append(shifts[0][0])
        seen.add(len(set(per_sample)))
    assert max(seen) >= 5, "six samples draw their own shifts (one per episode would give them one)"


def test_color_jitter_changes_each_sample_alike_across_its_frames_and_stays_in_range():
    batch = _shared_batch()
    batch["frames"][:] = batch["frames"][0]  # every frame the same picture: a sample's frames must stay equal
    augmented = augment_batch(batch, "color", torch.Generator().manual_seed(0))
    stacks = augmented["frames"][augmented["stacks"]]
    assert torch.equal(stacks[:, 0], stacks[:, 1]) and torch.equal(stacks[:, 1], stacks[:, 2])
    assert len({stacks[i, 0].float().mean().item() for i in range(6)}) == 6, "each sample its own change"
    grey = torch.full((2, 4, 4, 3), 100, dtype=torch.uint8)
    jittered = color_jitter(grey, torch.tensor([0, 1]), 0.3, torch.Generator().manual_seed(0))
    assert ((jittered >= 70) & (jittered <= 130)).all(), "a grey frame changes only by its brightness, ±30 %"


def test_no_augmentation_is_the_batch_itself():
    batch = _shared_batch()
    assert augment_batch(batch, "none", torch.Generator()) is batch
    both = augment_batch(batch, "shift+color", torch.Generator().manual_seed(0))
    unchanged = batch["frames"][batch["stacks"].reshape(-1)]
    assert both["frames"].shape == unchanged.shape == (18, 16, 16, 3) and not torch.equal(both["frames"], unchanged)
