"""Registry of task adapters by task id; the single place that lists the supported tasks."""

from __future__ import annotations

from lgrl.envs.adapters import (
    PegInsertionSideAdapter,
    PickCubeAdapter,
    StackCubeAdapter,
    TaskAdapter,
)
from lgrl.errors import UnknownTaskError

_ADAPTERS: dict[str, type[TaskAdapter]] = {
    cls.task_id: cls for cls in (PickCubeAdapter, StackCubeAdapter, PegInsertionSideAdapter)
}

TASK_IDS: list[str] = list(_ADAPTERS)


def get_adapter(task_id: str) -> TaskAdapter:
    """The adapter for ``task_id``; raises :class:`UnknownTaskError` naming the known tasks."""
    try:
        return _ADAPTERS[task_id]()
    except KeyError:
        raise UnknownTaskError(task_id, TASK_IDS) from None


def register_adapter(cls: type[TaskAdapter]) -> type[TaskAdapter]:
    """Add a user task (usable as a class decorator)."""
    if cls.task_id not in _ADAPTERS:
        TASK_IDS.append(cls.task_id)
    _ADAPTERS[cls.task_id] = cls
    return cls
