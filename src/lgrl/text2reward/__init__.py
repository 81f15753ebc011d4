"""Text2Reward (zero-shot): dense rewards written as code from a Pythonic environment abstraction.

- :mod:`~lgrl.text2reward.fields`: what the reward sees, derived from any task's adapter (one list
  that both the description and the reward state are built from);
- :mod:`~lgrl.text2reward.description`: that list as Python classes, for the prompt;
- :mod:`~lgrl.text2reward.function`: :class:`RewardFunction`, the sandboxed reward a trainer calls;
- :mod:`~lgrl.text2reward.generate`: the LLM path (prompt, code extraction, checks, re-asks);
- :mod:`~lgrl.text2reward.store`: the shipped reference rewards and reward files;
- :mod:`~lgrl.text2reward.check`: statistics of a reward over a short rollout.

Names load on first use, so that importing a light submodule (the file store) does not import
torch.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "EnvAbstraction": "lgrl.text2reward.fields",
    "describe": "lgrl.text2reward.description",
    "RewardFunction": "lgrl.text2reward.function",
    "GeneratedReward": "lgrl.text2reward.generate",
    "RewardGenerator": "lgrl.text2reward.generate",
    "RewardCode": "lgrl.text2reward.store",
    "load_reward": "lgrl.text2reward.store",
    "RewardFileError": "lgrl.text2reward.errors",
    "RewardGenerationError": "lgrl.text2reward.errors",
    "RewardCheck": "lgrl.text2reward.check",
    "check_reward": "lgrl.text2reward.check",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'lgrl.text2reward' has no attribute {name!r}")
    return getattr(import_module(_EXPORTS[name]), name)
