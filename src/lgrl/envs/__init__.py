"""Environments: task adapters, scene descriptions, and the batched CPU/GPU env layer."""

from lgrl.envs.registry import TASK_IDS, get_adapter, register_adapter
from lgrl.envs.state import TaskState

__all__ = ["TASK_IDS", "TaskState", "get_adapter", "make_env", "register_adapter"]


def make_env(*args, **kwargs):  # noqa: ANN002, ANN003 - thin lazy alias, see batched.make_env
    """Lazy alias of :func:`lgrl.envs.batched.make_env` (keeps ``import lgrl.envs`` light)."""
    from lgrl.envs.batched import make_env as _make_env

    return _make_env(*args, **kwargs)
