"""What the off-policy agents (TD3, SAC) share: a replay buffer that ``observe`` fills, and the
update-to-data accounting that decides how many gradient steps an ``update`` call takes.

``observe`` adds ``utd_ratio`` update credits per transition once the buffer holds
``learning_starts`` transitions; ``update`` takes ``max(1, floor(credit))`` steps (at most
``max_updates_per_call`` where set) and keeps the rest for the next call. With N envs and ``utd_ratio`` 1 that is N critic updates per
env step; ``utd_ratio = 1 / N`` gives one per env step.
"""

from __future__ import annotations

import math
from typing import Protocol

from torch import Tensor

from lgrl.rl.base import Agent
from lgrl.rl.buffers import ReplayBuffer

_EPS = 1e-9  # keeps 0.1 * 10 transitions = 0.9999999 from losing an update to float rounding


def earn_credit(credit: float, transitions: int, utd_ratio: float, warm: bool) -> float:
    """The update credit after storing ``transitions`` more: ``utd_ratio`` each, once ``warm``
    (the buffer holds enough to learn from)."""
    return credit + utd_ratio * transitions if warm else credit


def spend_credit(credit: float, at_least: int = 0) -> tuple[int, float]:
    """(gradient steps due now, the credit left): one per whole credit, at least ``at_least``;
    the fractional rest waits for the next call."""
    steps = max(at_least, math.floor(credit + _EPS))
    return steps, max(0.0, credit - steps)


class ReplayConfig(Protocol):
    learning_starts: int
    utd_ratio: float
    policy_delay: int
    batch_size: int
    buffer_size: int
    tau: float


def check_replay_config(c: ReplayConfig) -> None:
    """The checks every off-policy config shares (called from its ``__post_init__``)."""
    if c.policy_delay < 1 or c.batch_size < 1 or c.buffer_size < 1:
        raise ValueError("policy_delay, batch_size and buffer_size must be >= 1")
    if c.learning_starts > c.buffer_size:
        raise ValueError("learning_starts cannot exceed buffer_size (it would never start)")
    if c.utd_ratio <= 0:
        raise ValueError(f"utd_ratio must be > 0, got {c.utd_ratio}")
    if not 0.0 < c.tau <= 1.0:
        raise ValueError(f"tau must be in (0, 1], got {c.tau}")


class OffPolicyAgent(Agent):
    """An agent learning from a replay buffer at a configured update-to-data ratio."""

    config: ReplayConfig
    buffer: ReplayBuffer
    num_transitions: int
    _update_credit: float
    #: The most gradient steps one ``update`` call takes (None: all that are due). A caller that
    #: must answer between gradient steps (a stop signal: the trainer) sets it and calls
    #: ``update`` again while ``ready_to_update``; the steps it did not take stay in the credit,
    #: which the agent's checkpoint keeps. The gradient steps and their order are the same.
    max_updates_per_call: int | None = None

    def holds_experience(self) -> bool:
        return len(self.buffer) > 0

    def observe(
        self,
        obs: Tensor,
        action: Tensor,
        reward: Tensor,
        next_obs: Tensor,
        terminated: Tensor,
        truncated: Tensor,
    ) -> None:
        """Store N transitions; only ``terminated`` cuts the bootstrap (a time limit does not)."""
        obs, action, reward, next_obs, terminated, _ = self._transition(
            obs, action, reward, next_obs, terminated, truncated
        )
        self.buffer.add(obs, action, reward, next_obs, terminated)
        if self.obs_norm is not None:
            self.obs_norm.update(obs)
        n = obs.shape[0]
        self.num_transitions += n
        warm = len(self.buffer) >= self.config.learning_starts
        self._update_credit = earn_credit(self._update_credit, n, self.config.utd_ratio, warm)

    def ready_to_update(self) -> bool:
        """True once ``learning_starts`` transitions are stored and a whole update is due."""
        warm = len(self.buffer) >= max(1, self.config.learning_starts)
        return warm and self._update_credit + _EPS >= 1.0

    def _take_due_updates(self) -> int:
        """How many gradient steps this ``update`` call takes (at least 1); spends their credit."""
        if len(self.buffer) == 0:
            raise RuntimeError(f"{self.algo}.update() needs at least one observed transition")
        steps, self._update_credit = spend_credit(self._update_credit, at_least=1)
        most = self.max_updates_per_call
        if most is not None and steps > most:
            self._update_credit += steps - most
            steps = most
        return steps
