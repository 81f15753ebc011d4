"""A user's task module written against lgrl 0.1's plug-in API (``tests/data/user_task_v0_1.py``,
the task and primitive of 0.1's docs/adding-a-task.md) still loads, runs, and warns once per
renamed name, naming the new one; and the aliases themselves behave as the names they stand for.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

import lgrl
from cli_helpers import run_lgrl
from lgrl.deprecation import LgrlDeprecationWarning, reset_warned
from lgrl.primitives.base import Phase

TASK_FILE = Path(__file__).parent / "data" / "user_task_v0_1.py"
TASK_ID = "LgrlV01PlaceCubeOnPad-v1"

#: What each renamed name's warning must say: the old name and the new one.
RENAMED = {
    "Phase.GRIP": "Phase.CONTACT",
    "Phase.LIFT": "Phase.RETREAT",
    "TaskAdapter.object_frame": "lgrl.envs.task_object.object_frame",
    "TaskAdapter.object_attributes": "TaskObject(..., actor=...)",
}

#: A plan for the task that uses 0.1's touch primitive (its phase table names GRIP and LIFT).
TOUCH_PLAN = {
    "format": 1,
    "task": TASK_ID,
    "instruction": "Touch the middle of the green pad.",
    "provenance": {"source": "reference", "author": "tests"},
    "primitives": [
        {
            "name": "touch",
            "object": "Pad",
            "alternatives": [{"description": "its middle", "spec": {"position": "Pad.centre"}}],
        }
    ],
}


def test_the_version_is_semantic_and_0_2() -> None:
    assert lgrl.__version__ == "0.2.0"
    text = (Path(__file__).parents[1] / "pyproject.toml").read_text(encoding="utf-8")
    assert 'version = "0.2.0"' in text


def test_phase_aliases_are_the_new_members_and_warn_once() -> None:
    reset_warned()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert getattr(Phase, "GRIP") is Phase.CONTACT  # noqa: B009  (mypy knows no GRIP)
        assert getattr(Phase, "LIFT") is Phase.RETREAT  # noqa: B009
        assert Phase["GRIP"] is Phase.CONTACT
        assert getattr(Phase, "GRIP") == 2  # noqa: B009
    messages = [str(w.message) for w in caught]
    assert [w.category for w in caught] == [LgrlDeprecationWarning] * 2
    assert "Phase.GRIP" in messages[0] and "Phase.CONTACT" in messages[0]
    assert "Phase.LIFT" in messages[1] and "Phase.RETREAT" in messages[1]
    assert issubclass(LgrlDeprecationWarning, DeprecationWarning)
    assert [p.name for p in Phase] == ["PRE", "APPROACH", "CONTACT", "RETREAT"]
    with pytest.raises(AttributeError):
        getattr(Phase, "GRASP")  # noqa: B009  (an unknown name is still an error)


def deprecation_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if "LgrlDeprecationWarning" in line]


@pytest.mark.sim
def test_a_0_1_task_file_loads_runs_and_warns_once_per_renamed_name(tmp_path: Path) -> None:
    plan = tmp_path / "touch-plan.json"
    plan.write_text(json.dumps(TOUCH_PLAN), encoding="utf-8")
    listed = run_lgrl("tasks", "--refresh", "--json", "--task-module", str(TASK_FILE))
    assert listed.returncode == 0, listed.stderr[-3000:]
    assert TASK_ID in {task["id"] for task in json.loads(listed.stdout)}

    # The shipped plan (pick, transport) on 0.1's adapter, and 0.1's primitive through its
    # phase table: both run, and each renamed name warns once, from the user's file.
    for args in ([], ["--plan", str(plan)]):
        proc = run_lgrl(
            "eval", TASK_ID, "--task-module", str(TASK_FILE), "--policy", "base",
            "--episodes", "1", "--json", *args,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert json.loads(proc.stdout)["episodes"] == 1
        lines = deprecation_lines(proc.stderr)
        expected = [old for old in RENAMED if not old.startswith("Phase.") or args]
        assert len(lines) == len(expected), lines
        for old in expected:
            (line,) = [line for line in lines if old in line]
            assert RENAMED[old] in line and str(TASK_FILE.name) in line


def broken_copy(tmp_path: Path, old: str, new: str) -> Path:
    """The 0.1 task file under its own ids, its shipped plan the touch plan, with ``old``
    replaced by ``new`` (an API break)."""
    text = TASK_FILE.read_text(encoding="utf-8")
    assert old in text
    plan = {**TOUCH_PLAN, "task": "LgrlBrokenPad-v1", "primitives": [{**TOUCH_PLAN["primitives"][0], "name": "brokentouch"}]}  # fmt: skip
    text = text.replace(old, new).replace(TASK_ID, "LgrlBrokenPad-v1")
    text = text.replace('"touch"', '"brokentouch"') + f"\n\nPLAN = {plan!r}\n"
    path = tmp_path / "broken_task.py"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("old", "new", "part"),
    [
        ("self.object_frame(", "self.object_framez(", "its frames() fail"),
        ("Phase.GRIP:", "Phase.GRASP:", "fails to give the phase table of brokentouch(Pad)"),
    ],
)
def test_tasks_exercises_a_plug_in_so_a_break_is_one_line_naming_its_file(
    tmp_path: Path, old: str, new: str, part: str
) -> None:
    path = broken_copy(tmp_path, old, new)
    proc = run_lgrl("tasks", "--refresh", "--task-module", str(path))
    assert proc.returncode == 2, proc.stderr[-3000:]
    errors = [line for line in proc.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert part in errors[0] and str(path) in errors[0], errors[0]
