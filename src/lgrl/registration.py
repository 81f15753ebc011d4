"""One rule for every registry a user can add to (tasks, primitives): no silent replacement.

A name registered again by the same class (a task module imported once more, as every CPU worker
does) is a no-op; by another class it is refused with one line naming both places, unless the
caller says ``replace=True`` on purpose.
"""

from __future__ import annotations

import inspect

from lgrl.errors import LgrlError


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
