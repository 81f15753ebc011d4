"""One rule for every registry a user can add to (tasks, primitives): no silent replacement.

A name registered again by the same class (a task module imported once more, as every CPU worker
does) is a no-op; by another class it is refused with one line naming both places, unless the
caller says ``replace=True`` on purpose.

Registrations made while a task module is imported are recorded (:func:`recording_registrations`),
so a module that registers nothing (a typo in a decorator, the wrong file) is refused instead of
being loaded without effect.
"""

from __future__ import annotations

import inspect
from collections.abc import Iterator
from contextlib import contextmanager

from lgrl.errors import LgrlError

#: One list per open :func:`recording_registrations`, innermost last.
_RECORDERS: list[list[str]] = []


class DuplicateRegistrationError(LgrlError, ValueError):
    """A second, different definition under a name that is already registered."""


def same_definition(a: type, b: type) -> bool:
    """The same class, or the same class of the same file imported again under another name."""
    return a is b or (
        a.__qualname__ == b.__qualname__ and _file(a) is not None and _file(a) == _file(b)
    )


def _file(obj: type) -> str | None:
    try:
        return inspect.getsourcefile(obj)
    except TypeError:  # built-in or dynamically made
        return None


def where(obj: type) -> str:
    """``module.Class (file)``: where a class was defined, for messages."""
    return f"{obj.__module__}.{obj.__qualname__} ({_file(obj) or 'unknown file'})"


def check_new(kind: str, name: str, existing: type | None, new: type, replace: bool) -> None:
    """Refuse ``new`` under ``name`` when another definition holds it and ``replace`` is off."""
    if existing is None or replace or same_definition(existing, new):
        return
    raise DuplicateRegistrationError(
        f"{kind} {name!r} is already registered by {where(existing)}; {where(new)} registers it "
        f"again: rename one (or pass replace=True to replace it on purpose)"
    )


def record(kind: str, name: str) -> None:
    """Note a registration for every open :func:`recording_registrations` (a registry calls it
    for each user registration; built-ins loaded on first use are not the user's and skip it)."""
    for names in _RECORDERS:
        names.append(f"{kind} {name}")


@contextmanager
def recording_registrations() -> Iterator[list[str]]:
    """The registrations (``"task PickCube-v1"``, ``"primitive pick"``) made inside the block."""
    names: list[str] = []
    _RECORDERS.append(names)
    try:
        yield names
    finally:
        _RECORDERS.remove(names)
