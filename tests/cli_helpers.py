"""Run the installed ``lgrl`` console script the way a user would."""

from __future__ import annotations

import os
import subprocess
import sys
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
