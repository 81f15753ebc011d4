"""Deprecated names of the plug-in API, kept as aliases for one minor version.

A name renamed in a release stays usable until the next minor release; its first use in a process
warns once with a :class:`LgrlDeprecationWarning` (a :class:`DeprecationWarning`) that names its
replacement. ``lgrl`` shows these warnings by default (Python hides a plain DeprecationWarning
raised outside ``__main__``, which is where a task module loaded by ``--task-module`` lives).
The names and their replacements are listed in ``CHANGELOG.md`` and in the migration section of
``docs/adding-a-task.md``.
"""

from __future__ import annotations

import multiprocessing
import warnings


class LgrlDeprecationWarning(DeprecationWarning):
    """A name of lgrl's public API that was renamed or replaced; the message names the new one."""


_WARNED: set[str] = set()


def warn_renamed(old: str, new: str, *, removed_in: str = "0.3.0", stacklevel: int = 3) -> None:
    """Warn, once per process and name, that ``old`` is deprecated in favour of ``new``.

    Worker processes (which import a task module again) stay quiet: the main process has said it.
    """
    if old in _WARNED or multiprocessing.parent_process() is not None:
        return
    _WARNED.add(old)
    warnings.warn(
        f"{old} is deprecated and will be removed in lgrl {removed_in}; use {new}",
        LgrlDeprecationWarning,
        stacklevel=stacklevel,
    )


def reset_warned() -> None:
    """Forget which names have warned (for tests)."""
    _WARNED.clear()
