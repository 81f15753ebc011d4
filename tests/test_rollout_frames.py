"""Recorded frames split per episode (what ``lgrl eval --video`` writes one mp4 of each)."""

from __future__ import annotations

import numpy as np

from lgrl.rollout import RolloutResult


def test_frames_split_at_each_recorded_episode_end() -> None:
    frames = [np.full((2, 2, 3), i, dtype=np.uint8) for i in range(7)]
    result = RolloutResult(frames=frames, frame_ends=[(0, 3), (1, 7)])
    clips = result.episode_frames()
    assert [k for k, _ in clips] == [0, 1]
    assert [[int(f[0, 0, 0]) for f in clip] for _, clip in clips] == [[0, 1, 2], [3, 4, 5, 6]]
