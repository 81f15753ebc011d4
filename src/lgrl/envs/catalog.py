"""A cached listing of the registered tasks, so that ``lgrl tasks`` answers without importing
torch, ManiSkill or any task module when nothing they are defined in has changed.

Listing a task needs its adapter, and a task module defines its ManiSkill env class next to it, so
a cold listing imports the simulator (seconds). The listing is stored as JSON in ``tasks`` under
lgrl's cache root (:mod:`lgrl.caches`; default ``~/.cache/lgrl/tasks``), keyed by a fingerprint
of everything it depends on: the Python interpreter, every source and data file of the lgrl
package (size and modification time), the ``lgrl.tasks`` entry points with their modules' files,
and the ``--task-module`` sources. A change to any of them misses the cache and rebuilds it.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import json
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from lgrl.caches import cache_dir
from lgrl.fileio import OWN_FILE_LIMIT_CHARS, atomic_write_text, read_text_at_most

_PACKAGE_DIR = Path(__file__).resolve().parent.parent
CATALOG_FORMAT = 1


def _file_stamp(path: str | os.PathLike[str] | None) -> str:
    if path is None:
        return "-"
    try:
        st = os.stat(path)
    except OSError:
        return f"{path}:missing"
    return f"{os.path.realpath(path)}:{st.st_size}:{st.st_mtime_ns}"


def _module_file(name: str) -> str | None:
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    return spec.origin if spec is not None else None


def fingerprint(task_modules: list[str]) -> str:
    """Hash of what the listing depends on (see the module docstring)."""
    parts = [f"format {CATALOG_FORMAT}", sys.executable]
    for path in sorted(_PACKAGE_DIR.rglob("*")):
        if path.suffix in (".py", ".json", ".md"):
            parts.append(_file_stamp(path))
    for entry in sorted(entry_points(group="lgrl.tasks"), key=lambda e: e.name):
        module = entry.value.partition(":")[0]
        parts.append(f"{entry.name}={entry.value}:{_file_stamp(_module_file(module))}")
    for source in task_modules:
        is_file = source.endswith(".py") or os.path.exists(source)
        parts.append(
            _file_stamp(source) if is_file else f"{source}:{_file_stamp(_module_file(source))}"
        )
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:24]


def build_entries() -> list[dict[str, Any]]:
    """Every registered task as a JSON-ready dict (imports the task modules), each task's
    frames and phase tables run once first (:func:`lgrl.envs.plugin_check.check_task`)."""
    from lgrl.envs.plugin_check import check_task
    from lgrl.envs.registry import get_adapter, task_ids

    entries = []
    for task_id in task_ids():
        adapter = get_adapter(task_id)
        check_task(adapter)
        entry = adapter.scene().to_dict()
        entry["maniskill_id"] = adapter.maniskill_id
        entry["maniskill_episode_steps"] = adapter.default_episode_steps
        entry["episode_steps"] = adapter.profile().episode_steps
        entry["module"] = type(adapter).__module__
        entry["source"] = _source_file(type(adapter).__module__)
        entries.append(entry)
    return entries


def _source_file(module: str) -> str | None:
    """The file a task's adapter is defined in (a task file's module name is made up)."""
    found = sys.modules.get(module)
    path = getattr(found, "__file__", None)
    return str(Path(path).resolve()) if path else None


def task_entries(task_modules: list[str], refresh: bool = False) -> list[dict[str, Any]]:
    """The listing, from the cache when it is current; otherwise built (after loading
    ``task_modules``) and stored."""
    path = cache_dir("tasks") / f"{fingerprint(task_modules)}.json"
    if not refresh:
        try:
            cached = json.loads(read_text_at_most(path, OWN_FILE_LIMIT_CHARS))
            if isinstance(cached, list):
                return cached
        except (OSError, ValueError):
            pass
    from lgrl.envs.registry import load_task_module

    for source in task_modules:
        load_task_module(source)
    entries = build_entries()
    with contextlib.suppress(OSError):  # a read-only home: the listing is right, only not cached
        atomic_write_text(path, json.dumps(entries))
    return entries
