"""Claims on benchmark runs, so several ``lgrl bench`` processes can share one folder.

A claim is an exclusive ``flock`` on ``NAME.lock`` beside the claimed run (or file) ``NAME``. The kernel drops it when its process
exits, however it exits, so a killed benchmark leaves no stale claim to clean up (a PID file
would). Each process trains the runs nobody else holds: two processes on two cores or two GPUs
finish a benchmark in about half the time, with the same run directories as one.
"""

from __future__ import annotations

import fcntl
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def claim(target: Path, wait: bool = False) -> Iterator[bool]:
    """Hold ``target``'s lock for the block; yields False when another process holds it
    (without ``wait``) and True once this one does."""
    lock = target.with_name(target.name + ".lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    with lock.open("a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
