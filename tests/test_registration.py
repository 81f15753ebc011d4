"""No silent replacement: a task or primitive registered under a name another definition holds is
refused in one line naming both places, unless ``replace=True`` is said on purpose."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from lgrl.envs.adapters import PickCubeAdapter
from lgrl.envs.registry import get_adapter, register_adapter
from lgrl.primitives.pick import Pick
from lgrl.primitives.registry import get_primitive, register_primitive
from lgrl.registration import DuplicateRegistrationError

TASK_FILE = """
from lgrl.envs.adapters import PickCubeAdapter
from lgrl.envs.registry import register_adapter


@register_adapter
class MyPickCube(PickCubeAdapter):
    task_id = "PickCube-v1"
"""

PRIMITIVE_FILE = """
from lgrl.primitives.pick import Pick
from lgrl.primitives.registry import register_primitive


@register_primitive
class MyPick(Pick):
    name = "pick"
"""


@pytest.mark.parametrize(
    ("source", "what"), [(TASK_FILE, "task 'PickCube-v1'"), (PRIMITIVE_FILE, "primitive 'pick'")]
)
def test_a_user_file_reusing_a_builtin_name_is_refused_in_one_line(
    tmp_path: Path, source: str, what: str
) -> None:
    path = tmp_path / "mine.py"
    path.write_text(source)
    proc = subprocess.run(
        [sys.executable, "-m", "lgrl.cli.main", "tasks", "--task-module", str(path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and f"{what} is already registered by" in lines[0]
    assert "mine.py" in lines[0] and "replace=True" in lines[0]


def test_a_file_that_registers_only_a_primitive_is_a_task_module_too(tmp_path: Path) -> None:
    path = tmp_path / "grab.py"
    path.write_text(PRIMITIVE_FILE.replace('name = "pick"', 'name = "lgrl_test_grab"'))
    proc = subprocess.run(
        [sys.executable, "-m", "lgrl.cli.main", "tasks", "--task-module", str(path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "PickCube-v1" in proc.stdout


def test_the_same_class_again_is_no_replacement_and_replace_true_is_on_purpose() -> None:
    assert register_adapter(PickCubeAdapter) is PickCubeAdapter  # a worker importing it again
    assert register_primitive(Pick) is Pick

    class Twin(PickCubeAdapter):
        task_id = "PickCube-v1"

    with pytest.raises(DuplicateRegistrationError):
        register_adapter(Twin)
    assert type(get_adapter("PickCube-v1")) is PickCubeAdapter
    try:
        register_adapter(Twin, replace=True)
        assert type(get_adapter("PickCube-v1")) is Twin
    finally:
        register_adapter(PickCubeAdapter, replace=True)
    assert type(get_primitive("pick")) is Pick
