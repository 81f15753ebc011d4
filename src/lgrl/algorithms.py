"""The learners ``lgrl train --algo`` offers, registered once and read everywhere.

An algorithm names its agent class and its config class by import path (as Gymnasium's
``entry_point`` does), so the registry imports no torch: the CLI lists the algorithms and the
config resolves them without loading a network. ``TrainConfig`` holds one config instance per
algorithm, under the algorithm's name.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from lgrl.errors import InvalidOptionError


def _load(path: str) -> Any:
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class Algorithm:
    name: str
    #: ``module:Class`` of the agent (an :class:`lgrl.rl.base.Agent`).
    agent_path: str
    #: ``module:Class`` of its hyper-parameter dataclass.
    config_path: str
    #: Learns from a replay buffer (updating while the simulator steps) rather than from rollouts.
    off_policy: bool

    @property
    def agent_class(self) -> Any:
        return _load(self.agent_path)

    @property
    def config_class(self) -> type[Any]:
        cls: type[Any] = _load(self.config_path)
        return cls


#: Algorithm name -> its registration.
ALGORITHMS: dict[str, Algorithm] = {}


def register_algorithm(algorithm: Algorithm, replace: bool = False) -> Algorithm:
    """Add ``algorithm``; an existing name is refused unless ``replace`` is said on purpose."""
    if algorithm.name in ALGORITHMS and not replace:
        raise InvalidOptionError(
            f"an algorithm named {algorithm.name!r} is already registered "
            f"({ALGORITHMS[algorithm.name].agent_path}); pick another name or pass replace=True"
        )
    ALGORITHMS[algorithm.name] = algorithm
    return algorithm


def get_algorithm(name: str) -> Algorithm:
    """The registered algorithm ``name``; a one-line error listing the others."""
    if name not in ALGORITHMS:
        raise InvalidOptionError(f"unknown algorithm {name!r}; choose from {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


for _algorithm in (
    Algorithm("td3", "lgrl.rl.td3:TD3Agent", "lgrl.rl.td3:TD3Config", off_policy=True),
    Algorithm("ppo", "lgrl.rl.ppo:PPOAgent", "lgrl.rl.ppo:PPOConfig", off_policy=False),
    Algorithm("sac", "lgrl.rl.sac:SACAgent", "lgrl.rl.sac:SACConfig", off_policy=True),
):
    register_algorithm(_algorithm)
