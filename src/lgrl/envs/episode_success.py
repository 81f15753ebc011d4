"""Whether each env's episode has succeeded at any step so far: the one place that rule lives.

ManiSkill's ``success`` is a flag of the current state (a cube lifted, then dropped, is a success
only while it is up); an episode counts as a success if the flag was set at any step of it (its
``success_once``), which is what the LGRL paper and ManiSkill's evaluations count, what the
selector's evaluation rule learns from, and what every driver (the trainer, the residual env,
the Gymnasium wrappers, the evaluation rollout) reports. The backends of
:mod:`lgrl.envs.batched` keep it and hand it out as ``StepResult.episode_success``, so no driver
keeps its own.
"""

from __future__ import annotations

import torch

from lgrl.envs.state import TaskState


class EpisodeSuccess:
    """Per env (CPU bool tensors): success at any step of the current episode."""

    def __init__(self, num_envs: int):
        self.ever = torch.zeros(num_envs, dtype=torch.bool)

    def reset(self, state: TaskState) -> torch.Tensor:
        """Every env starts a new episode in ``state`` (its success counts, as any step's)."""
        self.ever = state.success.cpu().clone()
        return self.ever

    def step(self, final_state: TaskState, state: TaskState, done: torch.Tensor) -> torch.Tensor:
        """The episodes' success after a step that reached ``final_state`` (for an env that ended,
        ``done``, its finished episode's); an ended env's new episode then starts from its reset
        ``state``."""
        ever = self.ever | final_state.success.cpu()
        self.ever = torch.where(done.cpu(), state.success.cpu(), ever)
        return ever
