"""Experience storage: a circular replay buffer (off-policy) and a rollout buffer with GAE (PPO).

Both are preallocated torch tensors on one device and take whole batches of N env transitions, so
one CPU env and thousands of GPU envs go through the same code.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import torch
from torch import Tensor

from lgrl.rl.seeding import generator_state, make_generator, set_generator_state


class Batch(NamedTuple):
    """A sampled minibatch of transitions."""

    obs: Tensor
    action: Tensor
    reward: Tensor
    next_obs: Tensor
    terminated: Tensor  # float 0/1: 1 cuts the bootstrap (a true terminal, not a time limit)


def owned_cpu_copy(view: Tensor) -> Tensor:
    """A CPU tensor holding only ``view``'s elements. ``torch.save`` writes the whole storage under
    a view, and ``.cpu()`` of a CPU tensor is that same view: a 1M-slot buffer's first 12k
    transitions would be written at the size of all 1M. A view that is its whole storage (a full
    buffer) is returned as it is, not copied: no second buffer in memory at each checkpoint."""
    whole = view.storage_offset() == 0 and view.untyped_storage().nbytes() == view.nbytes
    return view.cpu() if whole and view.is_contiguous() else view.to("cpu", copy=True)


class ReplayBuffer:
    """Fixed-capacity FIFO of transitions; uniform sampling with its own seeded generator.

    Only ``terminated`` is stored: a time-limit truncation is not a terminal state, so its
    transition still bootstraps from ``next_obs``.
    """

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        act_dim: int,
        device: torch.device | str = "cpu",
        seed: int = 0,
    ):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self.obs_dim = obs_dim
        self.act_dim = act_dim
        self.device = torch.device(device)
        self.obs = torch.zeros(capacity, obs_dim, device=self.device)
        self.next_obs = torch.zeros(capacity, obs_dim, device=self.device)
        self.action = torch.zeros(capacity, act_dim, device=self.device)
        self.reward = torch.zeros(capacity, device=self.device)
        self.terminated = torch.zeros(capacity, dtype=torch.bool, device=self.device)
        self.pos = 0  # next slot to write
        self.size = 0
        self.generator = make_generator(seed, self.device)

    def __len__(self) -> int:
        return self.size

    def add(
        self, obs: Tensor, action: Tensor, reward: Tensor, next_obs: Tensor, terminated: Tensor
    ) -> None:
        """Append N transitions, overwriting the oldest once full."""
        n = obs.shape[0]
        if n > self.capacity:  # only the newest `capacity` would survive anyway
            obs, action, reward, next_obs, terminated = (
                t[n - self.capacity :] for t in (obs, action, reward, next_obs, terminated)
            )
            n = self.capacity
        idx = (self.pos + torch.arange(n, device=self.device)) % self.capacity
        self.obs[idx] = obs.to(self.device, torch.float32)
        self.action[idx] = action.to(self.device, torch.float32)
        self.reward[idx] = reward.to(self.device, torch.float32)
        self.next_obs[idx] = next_obs.to(self.device, torch.float32)
        self.terminated[idx] = terminated.to(self.device, torch.bool)
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, device: torch.device | str | None = None) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement, moved to ``device``."""
        if self.size == 0:
            raise RuntimeError("cannot sample from an empty replay buffer")
        idx = torch.randint(
            0, self.size, (batch_size,), generator=self.generator, device=self.device
        )
        out = device if device is not None else self.device
        return Batch(
            obs=self.obs[idx].to(out, non_blocking=True),
            action=self.action[idx].to(out, non_blocking=True),
            reward=self.reward[idx].to(out, non_blocking=True),
            next_obs=self.next_obs[idx].to(out, non_blocking=True),
            terminated=self.terminated[idx].to(out, torch.float32, non_blocking=True),
        )

    def state_dict(self) -> dict[str, Any]:
        """Filled slots only (a fresh 500k buffer is not written out), write position, sampler RNG."""
        n = self.size
        return {
            "capacity": self.capacity,
            "pos": self.pos,
            "size": n,
            "obs": owned_cpu_copy(self.obs[:n]),
            "action": owned_cpu_copy(self.action[:n]),
            "reward": owned_cpu_copy(self.reward[:n]),
            "next_obs": owned_cpu_copy(self.next_obs[:n]),
            "terminated": owned_cpu_copy(self.terminated[:n]),
            "generator": generator_state(self.generator),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["capacity"] != self.capacity:
            raise ValueError(
                f"replay buffer capacity mismatch: checkpoint {state['capacity']}, this buffer "
                f"{self.capacity}"
            )
        n = int(state["size"])
        for name in ("obs", "action", "reward", "next_obs", "terminated"):
            getattr(self, name)[:n] = state[name].to(self.device)
        self.size = n
        self.pos = int(state["pos"])
        set_generator_state(self.generator, state["generator"])


def compute_gae(
    rewards: Tensor,
    values: Tensor,
    next_values: Tensor,
    terminated: Tensor,
    dones: Tensor,
    gamma: float,
    gae_lambda: float,
) -> tuple[Tensor, Tensor]:
    """Generalised advantage estimation over (T, N) tensors; returns (advantages, returns).

    Row t is one transition: ``values[t]`` = V(s_t), ``next_values[t]`` = V(s_{t+1}) of the obs that
    ended that step (the final obs, for an env that finished). ``terminated`` cuts the bootstrap;
    ``dones`` (terminated or truncated) cuts the recursion at an episode boundary. A truncated,
    non-terminated step therefore gets delta = r + gamma * V(s_final) - V(s): exactly the standard
    fix of adding gamma * V(s_final) to its reward and treating it as done.
    """
    not_terminal = 1.0 - terminated.float()
    not_done = 1.0 - dones.float()
    deltas = rewards + gamma * next_values * not_terminal - values
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = deltas[t] + gamma * gae_lambda * not_done[t] * running
        advantages[t] = running
    return advantages, advantages + values


class RolloutBuffer:
    """On-policy storage for exactly ``num_steps`` steps of N envs (PPO); cleared after each update.

    ``actions`` holds the *unclipped* Gaussian samples, whose log-probs are in ``logprobs``.
    """

    FIELDS = (
        "obs",
        "actions",
        "logprobs",
        "rewards",
        "values",
        "next_values",
        "terminated",
        "dones",
    )

    def __init__(
        self,
        num_steps: int,
        num_envs: int,
        obs_dim: int,
        act_dim: int,
        device: torch.device | str = "cpu",
    ):
        self.num_steps = num_steps
        self.num_envs = num_envs
        self.obs_dim = obs_dim
        self.act_dim = act_dim
        self.device = torch.device(device)
        t, n = num_steps, num_envs
        self.obs = torch.zeros(t, n, obs_dim, device=self.device)
        self.actions = torch.zeros(t, n, act_dim, device=self.device)
        self.logprobs = torch.zeros(t, n, device=self.device)
        self.rewards = torch.zeros(t, n, device=self.device)
        self.values = torch.zeros(t, n, device=self.device)
        self.next_values = torch.zeros(t, n, device=self.device)
        self.terminated = torch.zeros(t, n, dtype=torch.bool, device=self.device)
        self.dones = torch.zeros(t, n, dtype=torch.bool, device=self.device)
        self.step = 0

    @property
    def full(self) -> bool:
        return self.step >= self.num_steps

    def add(self, **fields: Tensor) -> None:
        """Store one step: keyword per name in :attr:`FIELDS`, each shaped (N, ...)."""
        if self.full:
            raise RuntimeError("rollout buffer is full; run the update before adding more steps")
        if set(fields) != set(self.FIELDS):
            raise ValueError(f"RolloutBuffer.add needs exactly {self.FIELDS}, got {sorted(fields)}")
        for name, value in fields.items():
            getattr(self, name)[self.step] = value
        self.step += 1

    def clear(self) -> None:
        self.step = 0

    def advantages(self, gamma: float, gae_lambda: float) -> tuple[Tensor, Tensor]:
        """GAE advantages and returns of the filled steps, each (T, N)."""
        t = self.step
        return compute_gae(
            self.rewards[:t],
            self.values[:t],
            self.next_values[:t],
            self.terminated[:t],
            self.dones[:t],
            gamma,
            gae_lambda,
        )

    def state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = {"step": self.step, "num_envs": self.num_envs}
        for name in self.FIELDS:
            state[name] = owned_cpu_copy(getattr(self, name)[: self.step])
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["num_envs"] != self.num_envs:
            raise ValueError(
                f"rollout has {state['num_envs']} envs in the checkpoint, {self.num_envs} here"
            )
        self.step = int(state["step"])
        for name in self.FIELDS:
            getattr(self, name)[: self.step] = state[name].to(self.device)
