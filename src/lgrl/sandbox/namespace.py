"""Attribute access to nested-dict data, so code can read ``obs.cube.position`` from a state dict."""

from __future__ import annotations

from collections.abc import Iterator, Mapping


class AttrNamespace:
    """Read-only fields of one dict level: ``ns.name`` and ``ns["name"]`` both work.

    A plain class rather than :class:`types.SimpleNamespace` so that it offers nothing but its
    fields (no ``__dict__`` to write, no methods the attribute guard would have to allow).
    """

    __slots__ = ("_fields", "_path")
    _fields: dict[str, object]
    _path: str

    def __init__(self, fields: Mapping[str, object], path: str = "state"):
        object.__setattr__(self, "_fields", dict(fields))
        object.__setattr__(self, "_path", path)

    def field(self, name: str) -> object:
        """The field ``name``; an AttributeError naming the fields there are otherwise."""
        try:
            return self._fields[name]
        except KeyError:
            known = ", ".join(sorted(self._fields)) or "none"
            raise AttributeError(f"{self._path} has no field {name!r} (fields: {known})") from None

    def as_dict(self) -> dict[str, object]:
        return dict(self._fields)

    def __getattr__(self, name: str) -> object:
        if name.startswith("_"):
            raise AttributeError(name)
        return self.field(name)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"{self._path} is read-only")

    def __getitem__(self, name: str) -> object:
        return self.field(name)

    def __contains__(self, name: object) -> bool:
        return name in self._fields

    def __iter__(self) -> Iterator[str]:
        return iter(self._fields)

    def __len__(self) -> int:
        return len(self._fields)

    def __repr__(self) -> str:
        return f"{self._path}({', '.join(self._fields)})"
