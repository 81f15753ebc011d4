"""The package's own errors; each is one line the CLI prints without a traceback (exit status 2)."""

from __future__ import annotations

from lgrl.errors import LgrlError


class RewardFileError(LgrlError, ValueError):
    """A reward file that is missing or unreadable, or a task with no shipped reward."""


class RewardGenerationError(LgrlError, RuntimeError):
    """The LLM gave no usable reward function within its attempts."""
