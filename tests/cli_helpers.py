"""Run the installed ``lgrl`` console script the way a user would."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

LGRL = Path(sys.executable).with_name("lgrl")


def run_lgrl(
    *args: str, timeout: float = 300, env: dict | None = None
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(LGRL), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )


def error_lines(proc: subprocess.CompletedProcess) -> list[str]:
    """stderr lines that are not simulator warnings."""
    return [line for line in proc.stderr.splitlines() if line.strip() and "WARN" not in line]


def signal_once_training(
    args: list[str], ready: Path, signum: int, to_group: bool = False, after_s: float = 8
) -> tuple[int, str]:
    """Start ``lgrl ARGS``, wait until ``ready`` exists (a run's first evaluation), let it train
    ``after_s`` seconds, send ``signum`` (to its whole process group, as a terminal's Ctrl-C
    does, when ``to_group``), and return its exit status and stderr."""
    proc = subprocess.Popen(
        [str(LGRL), *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 240
        while not ready.exists():
            assert proc.poll() is None and time.monotonic() < deadline, "training never started"
            time.sleep(0.5)
        time.sleep(after_s)
        if to_group:
            os.killpg(proc.pid, signum)
        else:
            proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, err
