"""A user's task file, outside the package, through the CLI: listed, trained with CPU workers
(which import the file again), evaluated; bad task files fail with one line. And plans that break
a scene's roles: a plan file picking PickCube's goal marker, a plan made for another task, an LLM
answer picking the goal marker (re-asked).
"""

from __future__ import annotations

import json
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest

from cli_helpers import error_lines, run_lgrl
from lgrl.cli.main import main
from lgrl.envs import registry
from lgrl.planning.store import load_plan, plan_to_json, scene_for_task
from llm_server import FakeLLMServer, ScriptedPlanners

TASK_ID = "LgrlTestRaiseCube-v1"
BROKEN_ID = "LgrlTestBrokenCube-v1"

#: A complete task file: a ManiSkill env (PickCube with its goal straight above the cube), its
#: adapter (a graspable cube and a goal marker) and its plan.
TASK_FILE = textwrap.dedent(
    '''
    """RaiseCube: PickCube with the goal 8 cm straight above the cube."""

    from typing import Any

    import torch
    from mani_skill.envs.tasks.tabletop.pick_cube import PickCubeEnv
    from mani_skill.utils.registration import register_env
    from mani_skill.utils.structs.pose import Pose

    from lgrl.envs import register_adapter
    from lgrl.envs.adapters import TaskAdapter
    from lgrl.envs.profile import profile_with
    from lgrl.envs.scene import Role
    from lgrl.envs.task_object import Z_AXIS, Part, TaskObject, at_position

    TASK_ID = "LgrlTestRaiseCube-v1"


    @register_env(TASK_ID, max_episode_steps=40)
    class RaiseCubeEnv(PickCubeEnv):
        def _initialize_episode(self, env_idx, options):
            super()._initialize_episode(env_idx, options)
            goal = self.cube.pose.p[env_idx].clone()
            goal[:, 2] += 0.08
            self.goal_site.set_pose(Pose.create_from_pq(goal))


    @register_adapter
    class RaiseCubeAdapter(TaskAdapter):
        task_id = TASK_ID
        maniskill_id = TASK_ID
        instruction = "Raise the cube 8 cm."
        default_episode_steps = 40
        objects = (
            TaskObject(
                "Cube",
                "a 4 cm cube on the table",
                Role.GRASPABLE,
                keypoints={"centroid": Part("centre of the cube")},
                axes={"z_axis": Part("the cube's vertical edge", Z_AXIS)},
                actor="cube",
            ),
            TaskObject(
                "Lifted",
                "a point 8 cm above the cube",
                Role.GOAL,
                keypoints={"centroid": Part("the point")},
                pose=at_position("goal_pos"),
            ),
        )
        grasp_info_keys = {"Cube": "is_grasped"}

        def profile(self):
            return profile_with(25, primitive_params={"pick": {"pre_grasp_distance": 0.04}})

        def extra_fields(self):
            return (("goal_pos", (3,)),)

        def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
            return {"goal_pos": env.goal_site.pose.p}

        def plan_data(self) -> dict[str, Any]:
            return {
                "format": 1,
                "task": TASK_ID,
                "instruction": self.instruction,
                "provenance": {"source": "reference", "author": "tests"},
                "primitives": [
                    {
                        "name": "pick",
                        "object": "Cube",
                        "alternatives": [
                            {"description": "from above", "spec": {"position": "Cube.centroid"}}
                        ],
                    },
                    {
                        "name": "transport",
                        "object": "Cube",
                        "target": "Lifted",
                        "alternatives": [
                            {
                                "description": "straight up to the point",
                                "spec": {
                                    "object_keypoint": "Cube.centroid",
                                    "target_keypoint": "Lifted.centroid",
                                    "approach_axis": "ABSOLUTE_VERTICAL",
                                },
                            }
                        ],
                    },
                ],
            }
    '''
)


@pytest.fixture
def task_file(tmp_path: Path) -> Path:
    path = tmp_path / "raise_cube.py"
    path.write_text(TASK_FILE, encoding="utf-8")
    return path


@pytest.fixture
def isolated_tasks() -> Iterator[None]:
    """Task files loaded in this process are forgotten afterwards (else later envs' workers would
    import them too)."""
    registry.task_ids()  # the built-ins and entry points first
    adapters, ids = dict(registry._ADAPTERS), list(registry._TASK_IDS)
    sources = list(registry._TASK_SOURCES)
    modules = set(sys.modules)
    try:
        yield
    finally:
        registry._ADAPTERS.clear()
        registry._ADAPTERS.update(adapters)
        registry._TASK_IDS[:] = ids
        registry._TASK_SOURCES[:] = sources
        for name in set(sys.modules) - modules:
            if name.startswith(("lgrl_user_task_", "lgrl_test_")):
                del sys.modules[name]


def one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1, err
    return err[0]


# ---------------------------------------------------------------------------- a task file
def test_tasks_lists_the_task_file_with_its_roles(
    task_file: Path, isolated_tasks: None, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["tasks", "--task-module", str(task_file), "--json"]) == 0
    entries = {e["id"]: e for e in json.loads(capsys.readouterr().out)}
    assert {"PickCube-v1", "TakeLidOffSaucepan-v1", TASK_ID} <= set(entries)
    entry = entries[TASK_ID]
    assert entry["instruction"] == "Raise the cube 8 cm."
    assert {o["name"]: o["role"] for o in entry["objects"]} == {
        "Cube": "graspable",
        "Lifted": "goal marker",
    }
    assert entry["episode_steps"] == 25 and entry["maniskill_episode_steps"] == 40
    assert entry["source"] == str(task_file.resolve())
    # Its plan validates against its scene; the text listing names the roles too.
    assert load_plan(TASK_ID).primitives[1].signature() == "transport(Cube, Lifted, mode=DEFAULT)"
    assert main(["tasks", "--task-module", str(task_file)]) == 0
    assert "  Lifted (goal marker): a point 8 cm above the cube" in capsys.readouterr().out


def test_a_task_module_name_is_imported_and_passed_on_to_workers(
    tmp_path: Path,
    isolated_tasks: None,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    module_id = "LgrlTestModuleCube-v1"
    (tmp_path / "lgrl_test_tasks_module.py").write_text(TASK_FILE.replace(TASK_ID, module_id))
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["tasks", "--task-module", "lgrl_test_tasks_module", "--json"]) == 0
    assert module_id in {e["id"] for e in json.loads(capsys.readouterr().out)}
    assert "lgrl_test_tasks_module" in registry.task_module_sources()
    assert main(["tasks", "--task-module", "lgrl_test_no_such_module"]) == 2
    line = one_error_line(capsys)
    assert "task module 'lgrl_test_no_such_module' cannot be imported: No module named" in line
    (tmp_path / "lgrl_test_empty_module.py").write_text("VALUE = 1\n")
    assert main(["tasks", "--task-module", "lgrl_test_empty_module"]) == 2
    line = one_error_line(capsys)
    assert "task module 'lgrl_test_empty_module' registers no task and no primitive" in line
    assert "lgrl_test_empty_module" not in registry.task_module_sources()


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "raise_cube.py does not exist"),
        ("import no_such_package_xyz\n", "failed to import: ModuleNotFoundError"),
        (
            TASK_FILE.replace(TASK_ID, BROKEN_ID) + "\nraise RuntimeError('broken at the end')\n",
            "RuntimeError: broken at the end",
        ),
        ("import sys\nsys.exit(0)\n", "failed to import: SystemExit: 0"),
        (
            # An env id of its own: ManiSkill warns when one is registered twice.
            TASK_FILE.replace(TASK_ID, "LgrlTestUndecoratedCube-v1").replace(
                "@register_adapter\n", ""
            ),
            "registers no task and no primitive: decorate its TaskAdapter subclass with "
            "@register_adapter",
        ),
        (
            TASK_FILE.replace(TASK_ID, "LgrlTestNumberedCube-v1").replace(
                "task_id = TASK_ID", "task_id = 42"
            ),
            "task_id is 42; give it as one line of text",
        ),
    ],
    ids=[
        "missing",
        "import-error",
        "fails-after-registering",
        "exits",
        "registers-nothing",
        "id-not-text",
    ],
)
def test_a_bad_task_file_fails_with_one_line_and_registers_nothing(
    tmp_path: Path,
    isolated_tasks: None,
    capsys: pytest.CaptureFixture[str],
    content: str | None,
    message: str,
) -> None:
    path = tmp_path / "raise_cube.py"
    if content is not None:
        path.write_text(content, encoding="utf-8")
    assert main(["tasks", "--task-module", str(path)]) == 2
    line = one_error_line(capsys)
    assert line.startswith("lgrl tasks: error: task module ") and message in line
    assert TASK_ID not in registry.task_ids() and BROKEN_ID not in registry.task_ids()


def test_an_unknown_task_points_to_task_module(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", TASK_ID]) == 2
    line = one_error_line(capsys)
    assert f"unknown task {TASK_ID!r}; known tasks: PickCube-v1" in line
    assert line.endswith("(a task defined in a file needs --task-module FILE)")


@pytest.mark.sim
def test_train_and_eval_a_task_file_with_two_workers(task_file: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    trained = run_lgrl(
        "train", TASK_ID, "--task-module", str(task_file), "--algo", "td3", "--steps", "300",
        "--num-envs", "2", "--learning-starts", "100", "--eval-every", "200",
        "--eval-episodes", "2", "--final-eval-episodes", "2", "--video-episodes", "0",
        "--out", str(run), "--json",
        timeout=240,
    )  # fmt: skip
    assert trained.returncode == 0, trained.stderr[-3000:]
    result = json.loads(trained.stdout.strip().splitlines()[-1])
    assert result["steps"] == 300 and 0.0 <= result["success_rate"] <= 1.0
    assert (run / "checkpoints" / "last.pt").is_file()
    rows = (run / "metrics.csv").read_text().splitlines()
    assert [float(r.split(",")[0]) for r in rows[1:]] == [0, 200, 300]
    config = json.loads((run / "config.json").read_text())
    assert config["task_modules"] == [str(task_file.resolve())]
    assert json.loads((run / "plan.json").read_text())["task"] == TASK_ID

    evaluated = run_lgrl(
        "eval", TASK_ID, "--task-module", str(task_file), "--policy", str(run),
        "--episodes", "2", "--json",
    )  # fmt: skip
    assert evaluated.returncode == 0, evaluated.stderr[-3000:]
    summary = json.loads(evaluated.stdout)
    assert summary["episodes"] == 2 and summary["episode_steps"] == 25
    # The run remembers its task file: eval finds the task without --task-module.
    again = run_lgrl("eval", TASK_ID, "--policy", str(run), "--episodes", "1", "--json")
    assert again.returncode == 0, again.stderr[-3000:]
    assert json.loads(again.stdout)["episodes"] == 1


# ---------------------------------------------------------------------------- scene roles
def pick_cube_plan_picking_the_goal() -> dict:
    data = load_plan("PickCube-v1").to_json_dict()
    data["primitives"][0]["object"] = "Goal"
    data["primitives"][0]["alternatives"][0]["spec"]["position"] = "Goal.centroid"
    return data


def test_eval_refuses_a_plan_file_picking_the_goal_marker(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = tmp_path / "pick-goal.json"
    plan.write_text(json.dumps(pick_cube_plan_picking_the_goal()), encoding="utf-8")
    code = main(["eval", "PickCube-v1", "--policy", "base", "--plan", str(plan)])
    assert code == 2
    line = one_error_line(capsys)
    assert line.startswith(f"lgrl eval: error: plan file {plan} does not fit the PickCube-v1 scene")
    assert "Goal has the role 'goal marker' and cannot be picked; objects that can: Cube" in line


def test_eval_refuses_a_plan_made_for_another_task(tmp_path: Path) -> None:
    plan = tmp_path / "stack.json"
    plan.write_text(plan_to_json(load_plan("StackCube-v1")), encoding="utf-8")
    proc = run_lgrl("eval", "PickCube-v1", "--policy", "base", "--plan", str(plan))
    assert proc.returncode == 2
    lines = error_lines(proc)
    assert len(lines) == 1, proc.stderr
    assert "made for task 'StackCube-v1', not 'PickCube-v1'" in lines[0]


def test_an_llm_answer_picking_the_goal_marker_is_reasked(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    reference = load_plan("PickCube-v1")
    picks_goal = json.dumps(
        {
            "reasoning": "grab the goal",
            "primitives": [
                {"name": "pick", "object": "Goal"},
                {"name": "transport", "object": "Goal", "target": "Cube", "mode": "DEFAULT"},
            ],
        }
    )
    script = ScriptedPlanners(reference, overrides={"task": [picks_goal]})
    out = tmp_path / "plan.json"
    monkeypatch.setenv("LGRL_LLM_API_KEY", "sk-test")
    with FakeLLMServer(script) as server:
        code = main(
            ["plan", "PickCube-v1", "--llm", "openai", "--base-url", server.base_url]
            + ["--model", "fake-model", "--cache", "off", "--out", str(out)]
        )
    assert code == 0, capsys.readouterr().err
    planners = [r.planner() for r in server.requests]
    assert planners[:2] == ["task", "task"], "the task planner was asked twice"
    reask = server.requests[1].messages
    assert reask[-2] == {"role": "assistant", "content": picks_goal}
    assert "Goal has the role 'goal marker' and cannot be picked" in reask[-1]["content"]
    plan = load_plan(out, scene=scene_for_task("PickCube-v1"), expected_task="PickCube-v1")
    assert plan.to_json_dict()["primitives"] == reference.to_json_dict()["primitives"]
    assert plan.provenance.source == "llm"


@pytest.mark.sim
@pytest.mark.parametrize(
    ("change", "words"),
    [
        (("maniskill_id = TASK_ID", 'maniskill_id = "NoSuchEnv-v9"'), "is no registered ManiSkill"),
        (('actor="cube"', 'actor="nope"'), "has no attribute 'nope' (an object's actor)"),
    ],
    ids=["unknown-maniskill-env", "unknown-actor"],
)
def test_a_task_whose_env_or_actor_does_not_exist_is_one_line_naming_its_file(
    tmp_path: Path, change: tuple[str, str], words: str
) -> None:
    """Caught where the env is made, not as a traceback from the first state read."""
    path = tmp_path / "wrong_cube.py"
    path.write_text(TASK_FILE.replace(*change), encoding="utf-8")
    proc = run_lgrl(
        "eval", TASK_ID, "--policy", "base", "--episodes", "1", "--task-module", str(path)
    )
    assert proc.returncode == 2
    lines = error_lines(proc)
    assert len(lines) == 1 and words in lines[0] and "wrong_cube.py" in lines[0], proc.stderr
