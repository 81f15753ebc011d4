"""The stop request a training loop reads (lgrl.train.stopping): the first Ctrl-C or SIGTERM
sets it, a second one gets the handler from before, and leaving restores that handler."""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path

import pytest

from lgrl.train.stopping import RunStopped, stop_requests


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_the_first_signal_sets_the_request_and_the_second_gets_the_old_handler(
    signum: signal.Signals,
) -> None:
    seen: list[int] = []
    before = signal.signal(signum, lambda s, _f: seen.append(s))
    try:
        with stop_requests() as request:
            assert request.signum is None
            os.kill(os.getpid(), signum)
            assert request.signum == signum and seen == []
            os.kill(os.getpid(), signum)  # a second one: the handler from before
            assert seen == [signum]
        os.kill(os.getpid(), signum)
        assert seen == [signum, signum]
    finally:
        signal.signal(signum, before)


def test_outside_the_main_thread_signals_are_left_alone() -> None:
    handlers: list[object] = []

    def body() -> None:
        with stop_requests() as request:
            handlers.append(signal.getsignal(signal.SIGTERM))
            assert request.signum is None

    before = signal.getsignal(signal.SIGTERM)
    thread = threading.Thread(target=body)
    thread.start()
    thread.join()
    assert handlers == [before]


def test_a_stopped_run_exits_as_the_shell_reports_a_signal() -> None:
    stopped = RunStopped(signal.SIGTERM, 1234, Path("runs/x"))
    assert stopped.exit_code == 143 and "SIGTERM at env step 1234" in str(stopped)
    assert RunStopped(signal.SIGINT, 1, Path("r")).exit_code == 130
