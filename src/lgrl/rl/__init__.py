"""Learning algorithms: TD3, PPO and SAC behind one :class:`Agent` interface."""

from __future__ import annotations

from typing import Any, Protocol

import torch

from lgrl.algorithms import ALGORITHMS, Algorithm, get_algorithm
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


def make_agent(
    algo: str,
    obs_dim: int,
    act_dim: int,
    config: object | None = None,
    device: torch.device | str = "cpu",
) -> Agent:
    """Build the agent named ``algo`` (see :mod:`lgrl.algorithms`) with ``config`` (its defaults
    if None)."""
    registered = get_algorithm(algo)
    agent_cls: AgentFactory = registered.agent_class
    config_cls = registered.config_class
    config = config if config is not None else config_cls()
    if not isinstance(config, config_cls):
        raise TypeError(f"{algo} needs a {config_cls.__name__}, got {type(config).__name__}")
    return agent_cls(obs_dim, act_dim, config, device)


__all__ = [
    "ALGORITHMS",
    "Agent",
    "Algorithm",
    "PPOAgent",
    "PPOConfig",
    "SACAgent",
    "SACConfig",
    "TD3Agent",
    "TD3Config",
    "get_algorithm",
    "make_agent",
]
