"""Environments: task adapters, scene descriptions, and the batched CPU/GPU env layer.

Names load on first use, so that importing a light submodule (the task catalog, the registry)
does not import torch.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "get_adapter": "lgrl.envs.registry",
    "load_task_module": "lgrl.envs.registry",
    "register_adapter": "lgrl.envs.registry",
    "task_ids": "lgrl.envs.registry",
    "TaskState": "lgrl.envs.state",
    "make_env": "lgrl.envs.batched",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'lgrl.envs' has no attribute {name!r}")
    return getattr(import_module(_EXPORTS[name]), name)
