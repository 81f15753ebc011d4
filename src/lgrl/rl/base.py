"""The interface every learning agent offers the trainer, plus the input checks they share.

All methods take and return batched torch tensors over N envs. Actions are the *residual* a_re in
[-1, 1]; the residual env combines them as a = clip(a_p + lambda * a_re, -1, 1).
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import torch
from torch import Tensor

from lgrl.rl.networks import RunningNorm
from lgrl.rl.seeding import derive_seed, generator_state, make_generator, set_generator_state

if TYPE_CHECKING:
    from _typeshed import DataclassInstance


class Agent(ABC):
    """A residual RL agent: acts, stores experience, learns, and checkpoints exactly."""

    algo: str
    obs_dim: int
    act_dim: int
    device: torch.device
    obs_norm: RunningNorm | None
    #: Observations (N, obs_dim) -> the segment (N,) of its episode each env is in, e.g. the plan
    #: step (:meth:`lgrl.residual.env.ResidualEnv.plan_step_of`); an agent whose exploration is
    #: held for a while draws it again where the segment changes. None: episodes only.
    segment_of: Callable[[Tensor], Tensor] | None = None
    #: Observations (N, obs_dim) -> (N, act_dim) bool: which entries of the residual act on the
    #: applied action in each env's state (:meth:`lgrl.residual.env.ResidualEnv.acting_of`).
    #: None: every entry, always.
    acting_of: Callable[[Tensor], Tensor] | None = None

    @abstractmethod
    def act(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        """(N, obs_dim) -> (N, act_dim) residual in [-1, 1]; ``deterministic`` for evaluation."""

    @abstractmethod
    def value(self, obs: Tensor) -> Tensor:
        """(N,) critic value the affordance selector scores alternatives with (eq. 6/7)."""

    @abstractmethod
    def observe(
        self,
        obs: Tensor,
        action: Tensor,
        reward: Tensor,
        next_obs: Tensor,
        terminated: Tensor,
        truncated: Tensor,
    ) -> None:
        """Record N transitions. ``next_obs`` is the obs that ended the step (the final obs of a
        finished env, not its reset obs); ``terminated``/``truncated`` are bool (N,)."""

    @abstractmethod
    def ready_to_update(self) -> bool:
        """Whether :meth:`update` has something to learn from now."""

    @abstractmethod
    def update(self) -> dict[str, float]:
        """One round of learning; returns scalar metrics for logging."""

    @abstractmethod
    def holds_experience(self) -> bool:
        """Whether the agent holds collected experience that a checkpoint without its buffer
        would lose (a replay buffer's transitions, a part-collected PPO rollout)."""

    @abstractmethod
    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        """Networks, optimisers, counters and RNG streams (and stored experience when asked), as
        plain tensors/str/int/float/bool/list/dict so ``torch.load(weights_only=True)`` reads it."""

    @abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`; afterwards acting and learning continue bit-identically."""

    # Shared helpers -----------------------------------------------------------------------------

    def _setup(
        self, obs_dim: int, act_dim: int, device: torch.device | str, seed: int, normalize: bool
    ) -> None:
        """Dimensions, device, optional running obs normalisation and the two private RNG
        streams (acting, updating) every agent keeps, seeded per algorithm."""
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.device = torch.device(device)
        self.obs_norm = RunningNorm(obs_dim).to(self.device) if normalize else None
        self._act_generator = make_generator(derive_seed(seed, f"{self.algo}/act"), self.device)
        self._update_generator = make_generator(
            derive_seed(seed, f"{self.algo}/update"), self.device
        )

    def _common_state(self, config: DataclassInstance) -> dict[str, Any]:
        """The checkpoint entries every agent writes: identity, config, RNG streams, obs norm."""
        state: dict[str, Any] = {
            "algo": self.algo,
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "config": config_to_dict(config),
            "rng": {
                "act": generator_state(self._act_generator),
                "update": generator_state(self._update_generator),
            },
        }
        if self.obs_norm is not None:
            state["obs_norm"] = self.obs_norm.state_dict()
        return state

    def _load_common_state(self, state: dict[str, Any]) -> None:
        """Check a checkpoint is this agent's kind, then restore the RNG streams and obs norm."""
        check_dims(state, self.algo, self.obs_dim, self.act_dim)
        if ("obs_norm" in state) != (self.obs_norm is not None):
            raise ValueError("checkpoint and agent disagree on normalize_obs")
        if self.obs_norm is not None:
            self.obs_norm.load_state_dict(state["obs_norm"])
        set_generator_state(self._act_generator, state["rng"]["act"])
        set_generator_state(self._update_generator, state["rng"]["update"])

    def _normalize(self, obs: Tensor) -> Tensor:
        """Running-mean/std normalisation when the agent keeps an ``obs_norm`` (else identity)."""
        return self.obs_norm(obs) if self.obs_norm is not None else obs

    def _obs(self, obs: Tensor, name: str = "obs") -> Tensor:
        obs = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"{name} must be (N, {self.obs_dim}), got {tuple(obs.shape)}")
        return obs

    def _transition(
        self,
        obs: Tensor,
        action: Tensor,
        reward: Tensor,
        next_obs: Tensor,
        terminated: Tensor,
        truncated: Tensor,
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]:
        """Move one batch of transitions to the device with the dtypes and shapes the agents use."""
        obs = self._obs(obs)
        next_obs = self._obs(next_obs, "next_obs")
        n = obs.shape[0]
        action = torch.as_tensor(action, dtype=torch.float32, device=self.device)
        if action.shape != (n, self.act_dim):
            raise ValueError(f"action must be ({n}, {self.act_dim}), got {tuple(action.shape)}")
        if next_obs.shape[0] != n:
            raise ValueError(f"next_obs has {next_obs.shape[0]} rows, obs has {n}")
        reward = self._vector(reward, n, torch.float32, "reward")
        terminated = self._vector(terminated, n, torch.bool, "terminated")
        truncated = self._vector(truncated, n, torch.bool, "truncated")
        return obs, action, reward, next_obs, terminated, truncated

    def _vector(self, x: Tensor, n: int, dtype: torch.dtype, name: str) -> Tensor:
        x = torch.as_tensor(x, device=self.device).to(dtype)
        if x.shape != (n,):
            raise ValueError(f"{name} must be ({n},), got {tuple(x.shape)}")
        return x


def config_to_dict(config: DataclassInstance) -> dict[str, Any]:
    """A config dataclass as a checkpoint-safe dict (tuples become lists)."""

    def plain(value: Any) -> Any:
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        return value

    return {k: plain(v) for k, v in dataclasses.asdict(config).items()}


def check_dims(state: dict[str, Any], algo: str, obs_dim: int, act_dim: int) -> None:
    """Refuse a checkpoint of another algorithm or other dimensions with a message naming both."""
    found = (state.get("algo"), state.get("obs_dim"), state.get("act_dim"))
    if found != (algo, obs_dim, act_dim):
        raise ValueError(
            f"checkpoint is for (algo, obs_dim, act_dim) = {found}, this agent is "
            f"{(algo, obs_dim, act_dim)}"
        )
