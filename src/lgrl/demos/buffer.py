"""Demonstrations into a :class:`~lgrl.rl.buffers.ReplayBuffer`: RLPD's offline buffer.

RLPD draws half of every batch from the demonstrations (``SACAgent.set_offline_buffer``), so the
demos go into a buffer of their own that online data never overwrites.
"""

from __future__ import annotations

from typing import Literal

import torch

from lgrl.demos.storage import DemoFileError, DemoSet
from lgrl.errors import InvalidOptionError
from lgrl.rl.buffers import ReplayBuffer

RewardKind = Literal["sparse", "dense"]


def fill_replay_buffer(buffer: ReplayBuffer, demos: DemoSet, reward: RewardKind = "sparse") -> int:
    """Append every demo transition to ``buffer`` and return how many were added.

    ``reward`` picks the stored reward the agent learns from: ``sparse`` (the success flag) or
    ``dense`` (ManiSkill's normalised dense reward). Only ``terminated`` goes in: a buffer keeps
    no truncation flag, because a time limit is not a terminal state. Refuses a buffer that would
    overwrite demos (or earlier data) to fit them, since it would silently train on fewer demos.
    """
    if reward not in ("sparse", "dense"):
        raise InvalidOptionError(f"reward must be 'sparse' or 'dense', got {reward!r}")
    if (buffer.obs_dim, buffer.act_dim) != (demos.obs_dim, demos.action_dim):
        raise DemoFileError(
            f"the demos of {demos.task} have obs/action dims {demos.obs_dim}/{demos.action_dim}, "
            f"the buffer {buffer.obs_dim}/{buffer.act_dim}; use demos made for this env"
        )
    free = buffer.capacity - len(buffer)
    if len(demos) > free:
        raise InvalidOptionError(
            f"the replay buffer has room for {free} more transitions, the demos have "
            f"{len(demos)}; give it a capacity of at least {len(buffer) + len(demos)}"
        )
    rewards = demos.reward_sparse if reward == "sparse" else demos.reward_dense
    buffer.add(
        torch.from_numpy(demos.obs),
        torch.from_numpy(demos.action),
        torch.from_numpy(rewards),
        torch.from_numpy(demos.next_obs),
        torch.from_numpy(demos.terminated),
    )
    return len(demos)


def demo_replay_buffer(
    demos: DemoSet,
    reward: RewardKind = "sparse",
    device: torch.device | str = "cpu",
    seed: int = 0,
) -> ReplayBuffer:
    """A buffer holding exactly the demos (capacity = their transition count), for
    ``SACAgent.set_offline_buffer``."""
    buffer = ReplayBuffer(len(demos), demos.obs_dim, demos.action_dim, device=device, seed=seed)
    fill_replay_buffer(buffer, demos, reward)
    return buffer
