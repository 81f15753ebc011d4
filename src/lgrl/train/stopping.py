"""A run asked to stop checkpoints where it is, so that its resume loses nothing.

Ctrl-C sends SIGINT; cluster schedulers (SLURM, Kubernetes, Ray) send SIGTERM some seconds before
they kill a job. Without this the work since the last periodic checkpoint, up to
``checkpoint_every`` env steps, would be lost. The handler only sets a flag that the training loop
reads between env steps; the loop then writes its checkpoint and raises :class:`RunStopped`.
A second signal gets the handler that was there before (Ctrl-C twice stops at once).

The flag is answered within a bound wherever the time goes: the learner's updates due at one
env step are taken a few gradient steps at a time, with the flag read in between
(:func:`lgrl.train.trainer.learn_due_updates`), and work of many env steps (an evaluation, the
final video) reads it at every step through :meth:`StopRequest.check`.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import FrameType

from lgrl.errors import LgrlError
from lgrl.stop_signals import STOP_SIGNALS

RESUME_WITH_TRAIN = "go on with the same command and --resume"


class StopAsked(Exception):
    """Raised by :meth:`StopRequest.check` inside work that a stop signal cuts short; the
    training loop catches it, checkpoints and stops (it never reaches the user)."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"stop asked by signal {signum}")
        self.signum = signum


@dataclass
class StopRequest:
    """Set by the first stop signal: its number, else None."""

    signum: int | None = None

    def check(self) -> None:
        """Raise :class:`StopAsked` once a stop signal came: called at every step of work that
        would otherwise keep the signal waiting until it ends."""
        if self.signum is not None:
            raise StopAsked(self.signum)


class RunStopped(LgrlError):
    """The run stopped on a signal after writing its checkpoint; the exit status is the shell's
    128 + the signal number (130 for Ctrl-C, 143 for SIGTERM). ``go_on`` says how to continue:
    ``lgrl train``'s way by default; a command that resumes its runs itself (``lgrl bench``)
    says its own with :meth:`going_on_with`."""

    def __init__(
        self, signum: int, step: int, run_dir: Path, go_on: str = RESUME_WITH_TRAIN
    ) -> None:
        self.signum, self.step, self.run_dir = signum, step, run_dir
        super().__init__(
            f"stopped by {signal.Signals(signum).name} at env step {step}, its checkpoint "
            f"written in {run_dir}: {go_on}"
        )
        self.exit_code = 128 + signum

    def going_on_with(self, go_on: str) -> RunStopped:
        return RunStopped(self.signum, self.step, self.run_dir, go_on)


@contextmanager
def stop_requests() -> Iterator[StopRequest]:
    """A :class:`StopRequest` the stop signals set while the body runs. Python takes signals in
    the main thread only: elsewhere (a Ray trial's thread) the request is never set and the
    signal does what it did before."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    previous = {signum: signal.getsignal(signum) for signum in STOP_SIGNALS}

    def restore() -> None:
        for signum, handler in previous.items():
            signal.signal(signum, handler)

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        request.signum = signum
        restore()

    for signum in STOP_SIGNALS:
        signal.signal(signum, on_signal)
    try:
        yield request
    finally:
        restore()
