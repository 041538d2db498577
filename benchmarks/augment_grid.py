"""What the augmentations do to a training batch, by eye: a PNG grid of frame stacks as the network sees them,
unshifted, shifted one way per episode (dexvil before `dexvil.networks.augment`), with `augment_batch`'s
shift (one per sample), with DrQ's pad-and-random-crop (Kostrikov et al. 2020: replicate-pad 4 px, crop back at a random
offset, independently per sample) and with `augment_batch`'s colour jitter.

    python benchmarks/augment_grid.py --task pen --size 64 --out augment_grid.png

Collects 2 expert episodes (seeds 0-1) into a temporary dataset unless --dataset names one, then draws one batch
with the default (windows) sampler. Prints, per method, how many distinct shifts the batch's samples got.
The grid of the pen batch is committed as docs/results/augment/augment_grid.png.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import torch
import torch.nn.functional as F

from dexvil.data.dataset import DemoDataset, sample_order
from dexvil.jobs.collect import CollectConfig, collect
from dexvil.networks.augment import augment_batch, random_shift


def drq_shift(stacks: torch.Tensor, pad: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """DrQ's augmentation of (B, frames, H, W, 3) stacks: each sample padded (replicate) and cropped back at its
    own random offset, every frame of its stack alike; returns the stacks and the (B, 2) offsets."""
    batch, frames, height, width, _ = stacks.shape
    images = stacks.permute(0, 1, 4, 2, 3).reshape(batch, frames * 3, height, width).float()
    padded = F.pad(images, (pad, pad, pad, pad), mode="replicate")
    offsets = torch.randint(0, 2 * pad + 1, (batch, 2), generator=generator)
    crops = torch.stack([padded[i, :, dy:dy + height, dx:dx + width] for i, (dy, dx) in enumerate(offsets.tolist())])
    return crops.reshape(batch, frames, 3, height, width).permute(0, 1, 3, 4, 2).to(stacks.dtype), offsets - pad


def _offset(shifted: torch.Tensor, frame: torch.Tensor, pad: int = 4) -> tuple[int, int]:
    """The first (dy, dx) within ±pad that turns `frame` into `shifted` (edges replicated)."""
    side = frame.shape[0]
    for dy in range(-pad, pad + 1):
        for dx in range(-pad, pad + 1):
            rows, cols = (torch.arange(side) + dy).clamp(0, side - 1), (torch.arange(side) + dx).clamp(0, side - 1)
            if torch.equal(shifted, frame[rows][:, cols]):
                return dy, dx
    raise AssertionError("not a shift of the frame")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="pen")
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--dataset", help="an HDF5 dataset (default: 2 fresh expert episodes)")
    parser.add_argument("--samples", type=int, default=6, help="stacks shown (rows)")
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--out", default="augment_grid.png")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        dataset = Path(args.dataset) if args.dataset else Path(folder) / "demos.hdf5"
        if not args.dataset:
            collect(CollectConfig(task=args.task, episodes=2, out=dataset, size=args.size, workers=1), progress=False)
        data = DemoDataset(dataset, frames=3, split="train", camera="vil_camera", touch="binary")
        order = sample_order(data, "windows", 16, torch.Generator().manual_seed(0))
        batch = data.frame_batch(order[: args.batch_size])
    generator = torch.Generator().manual_seed(1)
    original = batch["frames"][batch["stacks"]]  # (B, 3, H, W, 3)
    per_episode = random_shift(batch["frames"], batch["frame_episodes"], 4, generator)[batch["stacks"]]
    shifted = augment_batch(batch, "shift", generator)
    drq, offsets = drq_shift(original, 4, generator)
    colored = augment_batch(batch, "color", generator)
    episodes = batch["frame_episodes"][batch["stacks"][:, -1]]
    ours = {tuple(_offset(a, b)) for a, b in zip(shifted["frames"][shifted["stacks"]][:, -1], original[:, -1])}
    print(f"batch of {len(original)} samples from {len(set(episodes.tolist()))} episodes; distinct shifts: "
          f"per episode {len(set(episodes.tolist()))}, augment_batch ≥ {len(ours)} (one per sample; samples whose "
          f"frames are uniform look alike under several), DrQ {len({tuple(o) for o in offsets.tolist()})}")
    blocks = (("unshifted", original), ("per episode", per_episode), ("shift", shifted["frames"][shifted["stacks"]]),
              ("DrQ", drq), ("color", colored["frames"][colored["stacks"]]))
    rows = torch.linspace(0, len(original) - 1, args.samples).long()
    figure, axes = plt.subplots(len(rows), 3 * len(blocks), figsize=(21, 1.6 * len(rows)), dpi=100)
    for row, sample in enumerate(rows.tolist()):
        for block, (name, stacks) in enumerate(blocks):
            for frame in range(3):
                axis = axes[row, 3 * block + frame]
                axis.imshow(stacks[sample, frame].numpy(), interpolation="nearest")
                axis.set_xticks([]), axis.set_yticks([])
                if row == 0:
                    axis.set_title(f"{name} t{frame - 2 or ''}", fontsize=8)
    figure.tight_layout()
    figure.savefig(args.out)
    print(args.out)


if __name__ == "__main__":
    main()
