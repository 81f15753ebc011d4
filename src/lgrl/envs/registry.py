"""Registry of task adapters by task id: the built-in tasks, installed task packages and task files.

Tasks come from three places, all through the same :func:`register_adapter`:

- the ManiSkill tasks lgrl adapts (PickCube, StackCube, PegInsertionSide), listed here;
- modules named by the ``lgrl.tasks`` entry-point group of any installed distribution (lgrl's own
  RLBench-analog tasks use it too), imported on the first lookup;
- a Python file given with ``--task-module FILE`` (:func:`load_task_module`).

A task module defines its ManiSkill env class (``@register_env``), its adapter
(``@register_adapter``) and its plan. CPU worker processes import the same modules again
(:func:`task_module_sources` travels with the env spec), so a task defined outside the package
trains with workers like a built-in one.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from importlib.metadata import entry_points
from pathlib import Path
from typing import TYPE_CHECKING

from lgrl.errors import LgrlError, TaskDefinitionError, UnknownTaskError
from lgrl.plaintext import first_control_character
from lgrl.registration import check_new, record, recording_registrations, where

if TYPE_CHECKING:
    from lgrl.envs.adapters.base import TaskAdapter

ENTRY_POINT_GROUP = "lgrl.tasks"

_ADAPTERS: dict[str, type[TaskAdapter]] = {}
#: Task ids in registration order.
_TASK_IDS: list[str] = []
#: Task modules loaded with --task-module (files as absolute paths, or module names), in load order.
_TASK_SOURCES: list[str] = []
_DISCOVERED = False


class TaskModuleError(LgrlError, ImportError):
    """A task module that is missing or fails to import."""


def register_adapter(cls: type[TaskAdapter], *, replace: bool = False) -> type[TaskAdapter]:
    """Add a task's adapter class (usable as a class decorator). Another class under a task id
    already registered (a built-in such as ``PickCube-v1``, or another file's) is refused in one
    line unless ``replace=True`` (:mod:`lgrl.registration`).

    Discovery runs first, so the built-in and installed tasks keep their places in the listing
    whatever module registers first.
    """
    _discover()
    for attr in ("task_id", "maniskill_id"):
        value = getattr(cls, attr, None)
        if not isinstance(value, str) or not value.strip() or first_control_character(value):
            raise TaskDefinitionError(
                f"{where(cls)}: {attr} is {value!r}; give it as one line of text, e.g. "
                "'PickCube-v1'"
            )
    check_new("task", cls.task_id, _ADAPTERS.get(cls.task_id), cls, replace)
    if cls.task_id not in _ADAPTERS:
        _TASK_IDS.append(cls.task_id)
    _ADAPTERS[cls.task_id] = cls
    record("task", cls.task_id)
    return cls


def _discover() -> None:
    """Register the built-in tasks and import every ``lgrl.tasks`` entry point, once.

    A task registered before this runs (a module imported directly, e.g. a task file run as a
    script) keeps its adapter: the built-ins never replace one of the same id.
    """
    global _DISCOVERED
    if _DISCOVERED:
        return
    _DISCOVERED = True
    from lgrl.envs.adapters import PegInsertionSideAdapter, PickCubeAdapter, StackCubeAdapter

    for cls in (PickCubeAdapter, StackCubeAdapter, PegInsertionSideAdapter):
        if cls.task_id not in _ADAPTERS:
            register_adapter(cls)
    for entry in entry_points(group=ENTRY_POINT_GROUP):
        try:
            entry.load()
        except Exception as err:  # a broken third-party task must not hide the others
            print(
                f"lgrl: warning: task entry point {entry.name!r} ({entry.value}) failed to "
                f"import: {type(err).__name__}: {err}",
                file=sys.stderr,
            )


def task_ids() -> list[str]:
    _discover()
    return list(_TASK_IDS)


def get_adapter(task_id: str) -> TaskAdapter:
    """The adapter for ``task_id``; raises :class:`UnknownTaskError` naming the known tasks."""
    _discover()
    try:
        return _ADAPTERS[task_id]()
    except KeyError:
        raise UnknownTaskError(task_id, _TASK_IDS) from None


def load_task_module(source: str) -> None:
    """Import a task module: a ``.py`` file path, or an importable module name.

    A file is imported under a name derived from its absolute path, so loading it twice (the CLI,
    then a worker) runs it once per process. A module that fails to import registers nothing:
    the tasks it registered before failing are removed again. A module that imports cleanly but
    registers no task and no primitive is refused too: it would be loaded for nothing (a missing
    decorator, the wrong file), and the user would only learn of it from an unknown-task error.
    A module name imported before (by an entry point, say) made its registrations then.
    """
    _discover()
    path = Path(source)
    if source.endswith(".py") or path.is_file():
        _load_task_file(source, path)
        return
    if source in _TASK_SOURCES:
        return
    imported_before = source in sys.modules
    with _registrations_undone_on_error(), recording_registrations() as made:
        try:
            importlib.import_module(source)
        except ImportError as err:
            hint = f" ({source} is a directory: name a .py file)" if path.is_dir() else ""
            raise TaskModuleError(
                f"task module {source!r} cannot be imported: {err}{hint}"
            ) from err
        except (Exception, SystemExit) as err:  # a module calling sys.exit() is a failure too
            raise TaskModuleError(
                f"task module {source!r} failed to import: {type(err).__name__}: {err}"
            ) from err
    if not made and not imported_before:
        raise _registers_nothing(repr(source))
    _TASK_SOURCES.append(source)


def _load_task_file(source: str, path: Path) -> None:
    resolved = str(path.resolve())
    if resolved in _TASK_SOURCES:
        return
    if not path.exists():
        raise TaskModuleError(f"task module {source} does not exist")
    if not path.is_file():
        raise TaskModuleError(f"task module {source} is not a file")
    digest = hashlib.sha256(resolved.encode()).hexdigest()[:12]
    name = f"lgrl_user_task_{path.stem}_{digest}"
    spec = importlib.util.spec_from_file_location(name, resolved)
    if spec is None or spec.loader is None:
        raise TaskModuleError(f"task module {source} cannot be imported as Python")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    with _registrations_undone_on_error(), recording_registrations() as made:
        try:
            spec.loader.exec_module(module)
        except (Exception, SystemExit) as err:  # a module calling sys.exit() is a failure too
            del sys.modules[name]
            raise TaskModuleError(
                f"task module {source} failed to import: {type(err).__name__}: {err}"
            ) from err
    if not made:
        del sys.modules[name]
        raise _registers_nothing(source)
    _TASK_SOURCES.append(resolved)


def _registers_nothing(source: str) -> TaskModuleError:
    return TaskModuleError(
        f"task module {source} registers no task and no primitive: decorate its TaskAdapter "
        "subclass with @register_adapter (lgrl.envs.registry) or its Primitive subclass with "
        "@register_primitive (lgrl.primitives.registry); see docs/adding-a-task.md"
    )


@contextmanager
def _registrations_undone_on_error() -> Iterator[None]:
    """Restore the adapter table if the body raises (a half-imported module's tasks go)."""
    adapters, ids = dict(_ADAPTERS), list(_TASK_IDS)
    try:
        yield
    except BaseException:
        _ADAPTERS.clear()
        _ADAPTERS.update(adapters)
        _TASK_IDS[:] = ids
        raise


def task_module_sources() -> tuple[str, ...]:
    """The task modules loaded in this process (files and module names), to load again in worker
    processes."""
    return tuple(_TASK_SOURCES)
