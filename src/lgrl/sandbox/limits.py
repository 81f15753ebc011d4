"""The sandbox's limits: what a caller sets, and how the child enforces them on itself.

CPU time is limited per call twice over: a ``SIGPROF`` interval timer (process CPU time, sub-second
precision) raises inside the code so the child survives and reports the line, and ``RLIMIT_CPU``
a little above it kills the child if the code is stuck in one long C call that never returns to
the interpreter. Memory is limited by ``RLIMIT_AS``: the child's address space may grow by
``memory_mb`` beyond its start-up footprint (numpy, and torch if used, are already mapped then).
The parent's wall-clock timeout (see :mod:`lgrl.sandbox.function`) is the last backstop.
"""

from __future__ import annotations

import math
import resource
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from types import FrameType

from lgrl.errors import InvalidOptionError

#: Seconds of CPU time between the interval timer and the kill by ``RLIMIT_CPU``.
RLIMIT_GRACE_S = 0.5


@dataclass(frozen=True)
class SandboxLimits:
    """Limits on untrusted code; the CPU and wall-clock ones apply to each call separately.

    ``cpu_seconds`` also bounds the code's top level (run once at start-up). ``memory_mb`` is the
    growth of the child's address space over its footprint after imports, so inputs, outputs and the
    code's own arrays all count. ``call_timeout_s`` (wall clock, enforced by the parent) should
    exceed ``cpu_seconds`` by a margin so that the CPU limit is the one that reports.
    ``start_timeout_s`` covers starting the child, torch's import (1-3 s) included.
    """

    cpu_seconds: float = 2.0
    memory_mb: int = 1024
    call_timeout_s: float = 10.0
    start_timeout_s: float = 60.0

    def __post_init__(self) -> None:
        for name in ("cpu_seconds", "memory_mb", "call_timeout_s", "start_timeout_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise InvalidOptionError(
                    f"SandboxLimits.{name} must be a positive number, got {value!r}"
                )


class CpuTimeExceeded(BaseException):
    """Raised into the running code by the CPU timer; a BaseException so no handler swallows it."""


class CpuBudget:
    """Arms both CPU limits around each run of untrusted code (see the module docstring)."""

    def __init__(self, seconds: float):
        self.seconds = seconds
        self._active = False
        _, self._hard = resource.getrlimit(resource.RLIMIT_CPU)
        signal.signal(signal.SIGPROF, self._on_timer)

    def _on_timer(self, signum: int, frame: FrameType | None) -> None:
        if self._active:
            self._active = False
            raise CpuTimeExceeded

    @contextmanager
    def armed(self) -> Iterator[None]:
        usage = resource.getrusage(resource.RUSAGE_SELF)
        used = usage.ru_utime + usage.ru_stime
        soft = math.ceil(used + self.seconds + RLIMIT_GRACE_S)
        if self._hard != resource.RLIM_INFINITY:
            soft = min(soft, self._hard)
        # Only the soft limit moves: a process cannot raise its hard limit again once lowered.
        resource.setrlimit(resource.RLIMIT_CPU, (soft, self._hard))
        self._active = True
        signal.setitimer(signal.ITIMER_PROF, self.seconds)
        try:
            yield
        finally:
            self._active = False
            signal.setitimer(signal.ITIMER_PROF, 0)
            resource.setrlimit(resource.RLIMIT_CPU, (self._hard, self._hard))


def address_space_bytes() -> int | None:
    """The process's current virtual memory size (Linux ``VmSize``); None where unknown."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def cap_memory(extra_mb: float) -> int | None:
    """Limit the address space to its current size plus ``extra_mb``; returns the cap in bytes.

    Without ``/proc`` (not Linux) the footprint is unknown and no cap is set; RLIMIT_AS is not
    enforced on macOS anyway.
    """
    current = address_space_bytes()
    if current is None:
        return None
    cap = current + int(extra_mb * 1024 * 1024)
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    return cap


def forbid_files_and_cores() -> None:
    """No core dumps, and no file may grow (Python ignores SIGXFSZ, so a write fails with EFBIG)."""
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))
