"""Learning algorithms: TD3, PPO and SAC behind one :class:`Agent` interface."""

from __future__ import annotations

from typing import Any, Protocol

import torch

from lgrl.rl.base import Agent
from lgrl.rl.ppo import PPOAgent, PPOConfig
from lgrl.rl.sac import SACAgent, SACConfig
from lgrl.rl.td3 import TD3Agent, TD3Config


class AgentFactory(Protocol):
    """An agent class's constructor as :func:`make_agent` calls it. The config is typed ``Any``
    because each class takes its own config class; :func:`make_agent` checks it at run time."""

    def __call__(
        self, obs_dim: int, act_dim: int, config: Any, device: torch.device | str
    ) -> Agent: ...


#: Algorithm name -> (agent class, config class), for the CLI and trainer.
AGENTS: dict[str, tuple[AgentFactory, type[object]]] = {
    "td3": (TD3Agent, TD3Config),
    "ppo": (PPOAgent, PPOConfig),
    "sac": (SACAgent, SACConfig),
}


def make_agent(
    algo: str,
    obs_dim: int,
    act_dim: int,
    config: object | None = None,
    device: torch.device | str = "cpu",
) -> Agent:
    """Build the agent named ``algo`` (a key of :data:`AGENTS`) with ``config`` (its defaults if None)."""
    if algo not in AGENTS:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {sorted(AGENTS)}")
    agent_cls, config_cls = AGENTS[algo]
    config = config if config is not None else config_cls()
    if not isinstance(config, config_cls):
        raise TypeError(f"{algo} needs a {config_cls.__name__}, got {type(config).__name__}")
    return agent_cls(obs_dim, act_dim, config, device)


__all__ = [
    "AGENTS",
    "Agent",
    "PPOAgent",
    "PPOConfig",
    "SACAgent",
    "SACConfig",
    "TD3Agent",
    "TD3Config",
    "make_agent",
]
