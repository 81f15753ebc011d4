"""The table of primitives by name: the only place plans, planners and the executor find them.

The built-in primitives are registered here, in :func:`_load_builtins`, on first use (their
modules do not import this one, so the registry sits above them with no import cycle); a user's
primitive registers with :func:`register_primitive` (a class decorator) before a plan that uses it
is validated.
"""

from __future__ import annotations

import types
from functools import cache
from typing import Annotated, Any, Union

from pydantic import Field, TypeAdapter

from lgrl.errors import LgrlError
from lgrl.planning.schemas import PlanStep, PrimitiveCall
from lgrl.primitives.base import Primitive
from lgrl.registration import check_new, record

_PRIMITIVES: dict[str, Primitive[Any, Any, Any]] = {}
_BUILTINS_LOADED = False


class UnknownPrimitiveError(LgrlError, KeyError):
    def __str__(self) -> str:
        return str(self.args[0])


def _load_builtins() -> None:
    global _BUILTINS_LOADED
    if not _BUILTINS_LOADED:
        _BUILTINS_LOADED = True
        from lgrl.primitives.pick import Pick
        from lgrl.primitives.transport import Transport

        for builtin in (Pick, Transport):  # the first entries: no name to clash with, not recorded
            _PRIMITIVES[builtin.name] = builtin()
        _adapters.cache_clear()


def register_primitive(
    cls: type[Primitive[Any, Any, Any]], *, replace: bool = False
) -> type[Primitive[Any, Any, Any]]:
    """Add a primitive class (usable as a decorator). Another class under a name already
    registered (a built-in such as ``pick``, or another file's) is refused in one line unless
    ``replace=True`` (:mod:`lgrl.registration`)."""
    _load_builtins()
    existing = _PRIMITIVES.get(cls.name)
    check_new("primitive", cls.name, type(existing) if existing else None, cls, replace)
    _PRIMITIVES[cls.name] = cls()
    _adapters.cache_clear()
    record("primitive", cls.name)
    return cls


def unregister_primitive(name: str) -> None:
    """Remove a primitive (e.g. one a test registered); unknown names are an error."""
    _load_builtins()
    get_primitive(name)
    del _PRIMITIVES[name]
    _adapters.cache_clear()


def primitives() -> dict[str, Primitive[Any, Any, Any]]:
    """Every registered primitive by name, in registration order."""
    _load_builtins()
    return dict(_PRIMITIVES)


def get_primitive(name: str) -> Primitive[Any, Any, Any]:
    _load_builtins()
    try:
        return _PRIMITIVES[name]
    except KeyError:
        raise UnknownPrimitiveError(
            f"unknown primitive {name!r}; primitives are {', '.join(_PRIMITIVES)}"
        ) from None


def primitive_of(step: PrimitiveCall) -> Primitive[Any, Any, Any]:
    return get_primitive(step.name)


@cache
def _adapters() -> tuple[TypeAdapter[list[PrimitiveCall]], TypeAdapter[list[PlanStep]]]:
    """Discriminated unions over the registered primitives' call and step schemas."""
    calls = tuple(p.call_model for p in _PRIMITIVES.values())
    steps = tuple(p.step_model for p in _PRIMITIVES.values())
    return TypeAdapter(_list_of(calls)), TypeAdapter(_list_of(steps))


def _list_of(types_: tuple[type[Any], ...]) -> Any:
    """``list[schema]`` of :func:`_tagged`, built at run time (so typed as ``Any``)."""
    return types.GenericAlias(list, (_tagged(types_),))


def _tagged(types: tuple[type[Any], ...]) -> Any:
    """One schema, or a union of several told apart by their ``name``."""
    if len(types) == 1:
        return types[0]
    return Annotated[Union[types], Field(discriminator="name")]  # noqa: UP007  (built at run time)


def validate_calls(data: Any) -> list[PrimitiveCall]:
    """Task-planner calls, each validated by its primitive's call schema."""
    _load_builtins()
    return _adapters()[0].validate_python(data)


def validate_steps(data: Any) -> list[PlanStep]:
    """Planned steps, each validated by its primitive's step schema."""
    _load_builtins()
    return _adapters()[1].validate_python(data)
