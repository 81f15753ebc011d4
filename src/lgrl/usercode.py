"""Errors raised by code a user wrote: task modules, with the adapters, envs and primitives in them.

Such an error is for the user to fix in their own file, and a traceback through lgrl's, torch's
and ManiSkill's frames buries the one frame that matters. So the CLI reports it in one line: the
file and line, the function, the exception (exit status 2). ``LGRL_DEBUG=1`` (or ``--debug``)
prints the traceback as well. An exception whose traceback passes through no user file is a fault
of lgrl or a library and keeps its traceback.

A user file is a task module loaded in this process (``--task-module``, a run's recorded
modules), or the package of a module an installed distribution declares as a task
(``lgrl.tasks`` entry points) outside lgrl itself.
"""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from types import TracebackType

from lgrl.errors import LgrlError

DEBUG_VARIABLE = "LGRL_DEBUG"
#: How much of an exception's message the line keeps: a message is the user's, of any length.
MESSAGE_CHARS = 300
_LGRL_PACKAGE = Path(__file__).resolve().parent


def debugging() -> bool:
    """Whether the user asked for tracebacks (``LGRL_DEBUG`` set to anything but 0)."""
    return os.environ.get(DEBUG_VARIABLE, "").strip() not in ("", "0")


class UserCodeError(LgrlError):
    """An exception raised in a user's file, as one line that names where and what; ``error``
    is that exception (None where it crossed from a worker process, which sends the line only:
    gymnasium raises a worker's error again from its message)."""

    def __init__(self, message: object, error: BaseException | None = None) -> None:
        super().__init__(str(message))
        self.error = error

    @classmethod
    def of(cls, where: UserFrame, error: BaseException) -> UserCodeError:
        try:
            said = str(error).strip()
        except Exception:  # a user's exception whose __str__ fails in turn
            said = ""
        text = said.splitlines()[0] if said else ""
        text = text if len(text) <= MESSAGE_CHARS else text[:MESSAGE_CHARS] + "..."
        what = type(error).__name__ + (f": {_printable(text)}" if text else "")
        return cls(
            f"{where.file}, line {where.line}, in {where.function}: {what} (raised by the task "
            f"module's own code: fix it there; {DEBUG_VARIABLE}=1 shows the traceback)",
            error,
        )


@dataclass(frozen=True)
class UserFrame:
    file: str
    line: int
    function: str


def _printable(text: str) -> str:
    """``text`` with control characters escaped, so a message cannot start a line of its own."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _module_roots(name: str) -> list[Path]:
    """Where module ``name``'s code lives: its top-level package's folder, or its file; none for
    a module not imported, or one of lgrl's own."""
    module = sys.modules.get(name.split(".")[0])
    if module is None:
        return []
    paths = [Path(p) for p in getattr(module, "__path__", [])]
    file = getattr(module, "__file__", None)
    roots = paths or ([Path(file)] if file else [])
    return [r.resolve() for r in roots if not r.resolve().is_relative_to(_LGRL_PACKAGE)]


def user_code_roots() -> list[Path]:
    """The files and folders holding user code loaded in this process."""
    from lgrl.envs.registry import ENTRY_POINT_GROUP, task_module_sources

    roots: list[Path] = []
    for source in task_module_sources():
        path = Path(source)
        roots += [path] if path.is_absolute() else _module_roots(source)
    for entry in entry_points(group=ENTRY_POINT_GROUP):
        roots += _module_roots(entry.module)
    return roots


def _in_user_code(file: str, roots: list[Path]) -> bool:
    path = Path(file)
    return any(path == root or path.is_relative_to(root) for root in roots)


def _innermost_user_frame(tb: TracebackType | None, roots: list[Path]) -> UserFrame | None:
    found = None
    while tb is not None:
        code = tb.tb_frame.f_code
        if _in_user_code(code.co_filename, roots):
            found = UserFrame(code.co_filename, tb.tb_lineno, code.co_qualname)
        tb = tb.tb_next
    return found


def user_code_error(error: BaseException) -> UserCodeError | None:
    """``error`` as a :class:`UserCodeError` when it (or an exception it was raised from) was
    raised through a user's file: the innermost such frame names where; None otherwise."""
    if isinstance(error, LgrlError):
        return error if isinstance(error, UserCodeError) else None
    roots = user_code_roots()
    seen: set[int] = set()
    current: BaseException | None = error
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        where = _innermost_user_frame(current.__traceback__, roots)
        if where is not None:
            return UserCodeError.of(where, current)
        current = current.__cause__ or current.__context__
    return None


@contextmanager
def in_one_line_across_processes() -> Iterator[None]:
    """In a worker process (a CPU simulator): an exception from user code leaves the body as a
    :class:`UserCodeError` of its one line, which crosses to the learner's process as it is
    (a traceback would not, and the learner could no longer tell whose code failed)."""
    try:
        yield
    except Exception as err:
        found = user_code_error(err)
        if found is None:
            raise
        if debugging():
            traceback.print_exception(err, file=sys.stderr)
        raise UserCodeError(str(found)) from None
