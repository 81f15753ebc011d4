"""An env whose reward is a function of the state each step reached: Text2Reward's LLM-written
rewards (or any other reward a baseline brings) replace the simulator's."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import torch

from lgrl.envs.batched import BatchedEnv, EnvWrapper, StepResult
from lgrl.envs.state import TaskState

#: (state the step reached, action taken) -> reward (N,).
RewardFn = Callable[[TaskState, torch.Tensor], torch.Tensor]


class RewardedEnv(EnvWrapper):
    """``env`` with its reward replaced by ``reward_fn`` on the step's final state (the state that
    ended an episode, not the next episode's first), so a reward for reaching success is paid.
    ``on_close`` releases what the reward holds (a sandboxed reward's child process)."""

    def __init__(
        self, env: BatchedEnv, reward_fn: RewardFn, on_close: Callable[[], None] | None = None
    ):
        super().__init__(env)
        self.reward_fn = reward_fn
        self._on_close = on_close
        self._action = torch.zeros(env.num_envs, env.action_dim, device=env.device)

    def step_async(self, action: torch.Tensor) -> None:
        self._action = action
        self.inner.step_async(action)

    def step_wait(self) -> StepResult:
        out = self.inner.step_wait()
        reward = self.reward_fn(out.final_state, self._action).to(out.reward.device)
        if reward.shape != out.reward.shape:
            raise ValueError(
                f"the reward function returned shape {tuple(reward.shape)}, expected "
                f"{tuple(out.reward.shape)} (one value per env)"
            )
        return dataclasses.replace(out, reward=reward.to(out.reward.dtype))

    def close(self) -> None:
        try:
            self.inner.close()
        finally:
            if self._on_close is not None:
                self._on_close()
