"""Start-up wall times of a few ``lgrl`` commands (best of 3): the console script should answer
``--help`` at once (the tests check it imports neither torch nor the LLM client; the times
themselves are too noisy for a test).

    .venv/bin/python benchmarks/cli_startup.py
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

LGRL = Path(sys.executable).with_name("lgrl")
COMMANDS = (["--help"], ["train", "--help"], ["tasks"])


def wall(args: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run([str(LGRL), *args], capture_output=True, check=True, timeout=120)
    return time.perf_counter() - start


def main() -> None:
    for command in COMMANDS:
        best = min(wall(command) for _ in range(3))
        print(f"lgrl {' '.join(command):<14} {best:.2f} s (best of 3)")


if __name__ == "__main__":
    main()
