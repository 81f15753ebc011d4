"""Every ```python block of README.md and docs/*.md runs as a script and exits 0.

Each block is written to a file in a fresh directory and run there with this interpreter, the way
a reader would run it. Blocks that build simulator envs are marked ``sim``; they must keep their
work behind ``if __name__ == "__main__":``, because CPU workers start with forkserver and import the
main script again.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_BLOCK = re.compile(r"^```python\n(.*?)^```$", re.DOTALL | re.MULTILINE)
#: What in a block means it runs the simulator.
_SIM = ("make_env", "make_eval_env", "mani_skill", "lgrl.train")
GUARD = 'if __name__ == "__main__":'


def python_blocks() -> list[tuple[str, str]]:
    """(id, code) of every python block, e.g. ``("docs/adding-a-task.md#1", ...)``."""
    blocks = []
    for doc in DOCS:
        for i, match in enumerate(_BLOCK.finditer(doc.read_text(encoding="utf-8")), start=1):
            blocks.append((f"{doc.relative_to(ROOT)}#{i}", match.group(1)))
    return blocks


BLOCKS = python_blocks()


def _params() -> list[object]:
    return [
        pytest.param(code, id=name, marks=[pytest.mark.sim] if uses_sim(code) else [])
        for name, code in BLOCKS
    ]


def uses_sim(code: str) -> bool:
    return any(word in code for word in _SIM)


def test_the_docs_have_python_examples() -> None:
    names = [name for name, _ in BLOCKS]
    assert any(n.startswith("README.md#") for n in names)
    assert sum(n.startswith("docs/adding-a-task.md#") for n in names) >= 2


#: Imports a block the way a CPU worker imports the main script (not as ``__main__``), with env
#: construction refused.
_AS_A_WORKER = """
import runpy, sys
import lgrl.envs.batched

def refuse(*args, **kwargs):
    raise SystemExit("an env was made at import time: put it behind the __main__ guard")

lgrl.envs.batched.make_env = refuse
import lgrl.train.evaluate
lgrl.train.evaluate.make_env = refuse
runpy.run_path(sys.argv[1], run_name="__mp_main__")
"""


@pytest.mark.parametrize(
    "code", [pytest.param(c, id=n) for n, c in BLOCKS if "make_env" in c or "make_eval_env" in c]
)
def test_examples_make_no_env_when_a_worker_imports_them(code: str, tmp_path: Path) -> None:
    assert GUARD in code
    script = tmp_path / "example.py"
    script.write_text(code, encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, "-c", _AS_A_WORKER, str(script)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]


@pytest.mark.parametrize("code", _params())
def test_example_runs_as_a_script(code: str, tmp_path: Path) -> None:
    script = tmp_path / "example.py"
    script.write_text(code, encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, f"stdout:\n{proc.stdout[-2000:]}\nstderr:\n{proc.stderr[-4000:]}"
