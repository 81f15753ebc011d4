"""The sandbox's one error class, so a caller (an LLM re-ask loop, a trainer) catches one thing."""

from __future__ import annotations

from typing import Literal

from lgrl.errors import LgrlError

#: Why the sandbox refused or stopped the code; lets a caller re-ask on ``refused``/``exception``
#: and drop a candidate on a limit.
Reason = Literal["refused", "exception", "cpu", "memory", "wall_clock", "crash", "input", "closed"]


class SandboxError(LgrlError, RuntimeError):
    """Untrusted code was refused, raised, or was stopped by a limit; the message is one line.

    ``reason`` says which (see :data:`Reason`); ``line`` is the line in the untrusted code, when known.
    """

    def __init__(self, message: str, *, reason: Reason, line: int | None = None):
        super().__init__(one_line(message))
        self.reason: Reason = reason
        self.line = line


def one_line(text: str, limit: int = 600) -> str:
    """Collapse ``text`` to one line of at most ``limit`` characters (it may come from the code)."""
    flat = " ".join(text.split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."
