"""Write frames as MP4 (H.264, via imageio's ffmpeg plugin) or GIF."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import imageio.v2 as imageio
import numpy as np

from dexvil.core.errors import ConfigError


def write_video(path: Path, frames: Sequence[np.ndarray], fps: int = 50) -> Path:
    """Write (H, W, 3) uint8 frames; the format follows the suffix (.mp4 or .gif)."""
    path = Path(path)
    if not len(frames):
        raise ValueError("No frames to write.")
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        imageio.mimwrite(path, list(frames), duration=1000 / fps, loop=0)
    elif suffix == ".mp4":
        with imageio.get_writer(path, fps=fps, codec="libx264", quality=8, macro_block_size=16) as writer:
            for frame in frames:
                writer.append_data(np.asarray(frame, np.uint8))
    else:
        raise ConfigError(f"Unknown video format {path.suffix!r}: use .mp4 or .gif.")
    return path
