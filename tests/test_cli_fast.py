"""The CLI answers at once: building the parser and every ``--help`` import neither torch nor the
LLM client. Start-up times of a few commands are printed (figures are noisy: nothing asserts on
them)."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from cli_helpers import LGRL
from lgrl.cli.main import COMMAND_MODULES

HEAVY = ("torch", "openai", "mani_skill", "sapien", "numpy", "pydantic")

HELP_EVERYTHING = f"""
import contextlib, io, json, sys
from lgrl.cli.main import build_parser

parser = build_parser()
helps = {{}}
for command in [None, *{list(COMMAND_MODULES)!r}]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        parser.parse_args(["--help"] if command is None else [command, "--help"])
    helps[command or ""] = out.getvalue()
heavy = sorted(m for m in sys.modules if m.split(".")[0] in {HEAVY!r})
print(json.dumps({{"helps": helps, "heavy": heavy}}))
"""


def test_help_of_every_command_imports_nothing_heavy() -> None:
    proc = subprocess.run(
        [sys.executable, "-c", HELP_EVERYTHING], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    found = json.loads(proc.stdout)
    assert found["heavy"] == []
    helps = found["helps"]
    assert all(name in helps[""] for name in COMMAND_MODULES)
    for command in COMMAND_MODULES:
        assert helps[command].startswith(f"usage: lgrl {command}")
        assert "--task-module FILE" in helps[command], command
    assert "graspable" in helps["tasks"] and "goal marker" in helps["tasks"]


def test_tasks_imports_no_llm_client() -> None:
    code = (
        "import sys, contextlib, io\n"
        "from lgrl.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert main(['tasks', '--json']) == 0\n"
        "print('openai' in sys.modules)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"


def _wall(*args: str) -> float:
    start = time.perf_counter()
    proc = subprocess.run([str(LGRL), *args], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return time.perf_counter() - start


def test_print_start_up_times(capsys: pytest.CaptureFixture[str]) -> None:
    """Best of 3 wall times of the console script (printed, not asserted: they are noisy)."""
    commands = [["--help"], ["train", "--help"], ["tasks"]]
    times = {" ".join(c): min(_wall(*c) for _ in range(3)) for c in commands}
    with capsys.disabled():
        print()
        for command, seconds in times.items():
            print(f"  lgrl {command:<14} {seconds:.2f} s (best of 3)")
