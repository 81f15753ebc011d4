"""Environments: task adapters, scene descriptions, and the batched CPU/GPU env layer."""

from typing import Any

from lgrl.envs.registry import get_adapter, load_task_module, register_adapter, task_ids
from lgrl.envs.state import TaskState

__all__ = [
    "TaskState",
    "get_adapter",
    "load_task_module",
    "make_env",
    "register_adapter",
    "task_ids",
]


def make_env(*args: Any, **kwargs: Any) -> Any:
    """Lazy alias of :func:`lgrl.envs.batched.make_env` (keeps ``import lgrl.envs`` light)."""
    from lgrl.envs.batched import make_env as _make_env

    return _make_env(*args, **kwargs)
