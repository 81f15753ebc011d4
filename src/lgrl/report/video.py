"""Evaluation videos as mp4 (imageio's ffmpeg plugin, shipped as a wheel)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import imageio.v2 as imageio
import numpy as np
from numpy.typing import NDArray


def write_mp4(frames: Sequence[NDArray[Any]], path: Path, fps: int = 20) -> Path:
    """Encode RGB uint8 frames (H, W, 3) to ``path``; written to a temporary name first."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.mp4")
    # Not ``with get_writer(...) as writer``: imageio's stub types __enter__ as returning the base
    # class, which lacks append_data (at run time it returns the writer itself).
    writer = imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=1)
    with writer:
        for frame in frames:
            writer.append_data(np.asarray(frame, dtype=np.uint8))
    tmp.replace(path)
    return path
