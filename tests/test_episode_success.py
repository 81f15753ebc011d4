"""Success at any step of an episode, as every backend reports it (``StepResult.episode_success``),
so no driver keeps its own count (issue 20, item 5)."""

from __future__ import annotations

import torch

from lgrl.envs.episode_success import EpisodeSuccess
from lgrl.envs.state import TaskState


def states(*flags: int) -> TaskState:
    return TaskState({"success": torch.tensor(flags, dtype=torch.float32).reshape(-1, 1)})


def test_a_success_counts_for_the_rest_of_its_episode_and_not_for_the_next() -> None:
    tracker = EpisodeSuccess(2)
    assert tracker.reset(states(0, 0)).tolist() == [False, False]
    no = torch.tensor([False, False])
    assert tracker.step(states(1, 0), states(1, 0), no).tolist() == [True, False]
    # Env 0's cube is dropped again: its episode has still succeeded.
    assert tracker.step(states(0, 0), states(0, 0), no).tolist() == [True, False]
    # Both end; env 1 at a successful last step. The next episodes start from their reset states.
    ended = torch.tensor([True, True])
    assert tracker.step(states(0, 1), states(0, 0), ended).tolist() == [True, True]
    assert tracker.step(states(0, 0), states(0, 0), no).tolist() == [False, False]


def test_a_reset_state_that_is_already_a_success_counts() -> None:
    tracker = EpisodeSuccess(1)
    tracker.reset(states(1))
    assert tracker.step(states(0), states(0), torch.tensor([False])).tolist() == [True]
