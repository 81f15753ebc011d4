"""The CLI answers at once: building the parser and every ``--help`` import neither torch nor the
LLM client (the start-up times themselves are measured by ``benchmarks/cli_startup.py``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from lgrl.cli.main import command_modules

HEAVY = ("torch", "openai", "mani_skill", "sapien", "numpy", "pydantic")

HELP_EVERYTHING = f"""
import contextlib, io, json, sys
from lgrl.cli.main import build_parser

parser = build_parser()
helps = {{}}
for command in [None, *{command_modules()!r}]:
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
    assert all(name in helps[""] for name in command_modules())
    for command in command_modules():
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


def test_a_current_task_listing_imports_no_torch_and_a_changed_task_file_refreshes_it(
    tmp_path: Path,
) -> None:
    """``lgrl tasks`` caches its listing keyed by the files tasks are defined in."""
    from test_user_tasks import TASK_FILE, TASK_ID

    task = tmp_path / "cached_task.py"
    task.write_text(TASK_FILE, encoding="utf-8")
    env = {**os.environ, "LGRL_CACHE_DIR": str(tmp_path / "cache")}
    code = (
        "import sys, contextlib, io, json\n"
        "from lgrl.cli.main import main\n"
        "out = io.StringIO()\n"
        "with contextlib.redirect_stdout(out):\n"
        f"    assert main(['tasks', '--json', '--task-module', {str(task)!r}]) == 0\n"
        "ids = [e['id'] for e in json.loads(out.getvalue())]\n"
        "print(json.dumps({'ids': ids, 'torch': 'torch' in sys.modules}))\n"
    )

    def listing() -> dict[str, object]:
        proc = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env
        )
        assert proc.returncode == 0, proc.stderr
        found: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
        return found

    cold, warm = listing(), listing()
    assert TASK_ID in cold["ids"] and cold["torch"]  # type: ignore[operator]
    assert warm == {"ids": cold["ids"], "torch": False}
    renamed = TASK_ID.replace("-v1", "Renamed-v1")
    task.write_text(TASK_FILE.replace(TASK_ID, renamed), encoding="utf-8")
    assert renamed in listing()["ids"]  # type: ignore[operator]
