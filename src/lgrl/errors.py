"""User-facing errors: each carries a one-line message that names the problem and the fix."""

from __future__ import annotations


class LgrlError(Exception):
    """Base for errors the CLI prints as one line (exit status 2) instead of a traceback."""

    exit_code = 2


class UnknownTaskError(LgrlError, ValueError):
    """A task id that no adapter is registered for."""

    def __init__(self, task_id: str, known: list[str]):
        super().__init__(f"unknown task {task_id!r}; known tasks: {', '.join(map(str, known))}")
        self.task_id = task_id
        self.known = known


class VulkanUnavailableError(LgrlError, RuntimeError):
    """ManiSkill found no Vulkan device; the message says how to install one."""


class InvalidOptionError(LgrlError, ValueError):
    """An option value that cannot work (e.g. num_envs < 1, an unknown backend)."""


class TaskDefinitionError(LgrlError, ValueError):
    """A task adapter that cannot work as written (an id that is not text, a ManiSkill env that
    is not registered): the message names the class and what to fix in its file."""
