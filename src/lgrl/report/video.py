"""Evaluation videos as mp4 (imageio's ffmpeg plugin, shipped as a wheel)."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np


def write_mp4(frames: list[np.ndarray], path: Path, fps: int = 20) -> Path:
    """Encode RGB uint8 frames (H, W, 3) to ``path``; written to a temporary name first."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.mp4")
    with imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=1) as writer:
        for frame in frames:
            writer.append_data(np.asarray(frame, dtype=np.uint8))
    tmp.replace(path)
    return path
