"""One home for the ``with obj: ...`` protocol of objects that hold a process or a simulator."""

from __future__ import annotations

from typing import Self


class Closing:
    """Mixin: ``with obj:`` returns ``obj`` and calls ``obj.close()`` at the end, also on error."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
