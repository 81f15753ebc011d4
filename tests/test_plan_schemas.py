"""Plan schemas, scene validation, robust JSON extraction, and the shipped plan files."""

from __future__ import annotations

import json

import pytest
import torch
from pydantic import ValidationError

from lgrl.envs.registry import task_ids
from lgrl.errors import UnknownTaskError
from lgrl.llm.jsonparse import NoJSONError, extract_json
from lgrl.planning import PlanFileError, load_plan, plan_to_json
from lgrl.planning.plan import Plan, TaskPlanAnswer, plan_problems, task_plan_problems
from lgrl.planning.scene_check import object_problem
from lgrl.planning.schemas import ModalityAnswer, describe_validation_error
from lgrl.planning.store import scene_for_task, shipped_plan_path
from lgrl.primitives.pick import Pick, PickCall, PickSpec
from lgrl.primitives.transport import Transport, TransportCall, TransportMode, TransportSpec

pick_spec_problems = Pick().spec_problems
transport_spec_problems = Transport().spec_problems

PEG = scene_for_task("PegInsertionSide-v1")
PICK_PEG = PickCall(name="pick", object="Peg")
INSERT = TransportCall(name="transport", object="Peg", target="Hole", mode="INSERT")


# --- JSON in LLM replies -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        '{"a": [1, 2]}',
        '  \n{"a": [1, 2]}\n',
        'Here you go:\n```json\n{"a": [1, 2]}\n```\nHope it helps.',
        '```\n{"a": [1, 2]}\n```',
        'I think {"a": [1, 2]} is right.',
        'Reasoning: use {braces} carefully. Answer: {"a": [1, 2]}',
    ],
    ids=["plain", "padded", "json-fence", "bare-fence", "prose", "prose-with-braces"],
)
def test_json_is_found_plain_fenced_or_in_prose(text):
    assert extract_json(text) == {"a": [1, 2]}


def test_one_object_repeated_or_followed_by_stray_brackets_is_still_one_answer():
    assert extract_json('{"a": 1}\n\nAgain: {"a": 1}') == {"a": 1}
    assert extract_json('{"a": [1]} }}} garbage') == {"a": [1]}


def test_json_fence_is_preferred_over_other_fences():
    text = '```python\nprint({"x": 0})\n```\n```json\n{"a": 1}\n```'
    assert extract_json(text) == {"a": 1}


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("", "empty"),
        ("no data here", "no JSON"),
        ('{"a": 1,, }', "invalid JSON"),
        ("__import__('os').system('true')", "no JSON"),
        ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
        ('{"a": ' + "9" * 5000 + "}", "integer longer than Python converts"),
        ('Here: {"b": ' + "[" * 100_000 + "]" * 100_000 + "}", "nested too deeply"),
        ('{"a": 1}\n{"a": 2}', "more than one JSON object; answer with exactly one"),
        ('Plan: {"a": 1}. Or rather {"b": {"c": 2}}', "more than one JSON object"),
    ],
)
def test_replies_without_json_are_rejected_as_data(text, words):
    with pytest.raises(NoJSONError, match=words):
        extract_json(text)


# --- schemas -------------------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["Cube\nlgrl plan: ok", "Cube\x1b[31m", "Cu\x00be", "a\tb"])
def test_names_and_descriptions_with_control_characters_are_refused(text):
    with pytest.raises(ValidationError) as info:
        TaskPlanAnswer.model_validate({"primitives": [{"name": "pick", "object": text}]})
    assert "contains the control character" in describe_validation_error(info.value)
    with pytest.raises(ValidationError):
        ModalityAnswer.model_validate({"alternatives": [f"grasp {text}"]})


def test_a_validation_message_escapes_the_answers_own_keys():
    with pytest.raises(ValidationError) as info:
        ModalityAnswer.model_validate({"alternatives": ["top"], "x\nlgrl plan: ok": 1})
    message = describe_validation_error(info.value)
    assert "\n" not in message and "'x\\nlgrl plan: ok': Extra inputs" in message


def test_task_plan_answer_parses_calls():
    answer = TaskPlanAnswer.model_validate(
        {
            "primitives": [
                {"name": "pick", "object": "Peg"},
                {"name": "transport", "object": "Peg", "target": "Hole", "mode": "INSERT"},
            ]
        }
    )
    assert [c.signature() for c in answer.primitives] == [
        "pick(Peg)",
        "transport(Peg, Hole, mode=INSERT)",
    ]
    assert answer.primitives[1].mode is TransportMode.INSERT


@pytest.mark.parametrize(
    "call",
    [
        {"name": "transport", "object": "Peg", "mode": "INSERT"},  # no target
        {"name": "transport", "object": "Peg", "target": "Hole", "mode": "THROW"},
        {"name": "pick", "object": "Peg", "target": "Hole"},  # pick takes no target
        {"name": "push", "object": "Peg"},
        {"name": "pick", "object": ""},
    ],
)
def test_bad_calls_are_schema_errors(call):
    with pytest.raises(ValidationError):
        TaskPlanAnswer.model_validate({"primitives": [call]})


def test_schema_errors_read_as_one_line():
    with pytest.raises(ValidationError) as info:
        PickSpec.model_validate({"z_axis": "ABSOLUTE_VERTICAL", "colour": "red"})
    text = describe_validation_error(info.value)
    assert "position: Field required" in text and "colour" in text and "\n" not in text


def test_modality_alternatives_are_bounded_and_distinct():
    assert ModalityAnswer.model_validate({"alternatives": ["from the head", "from the end"]})
    for bad in ([], ["a", "A"], ["a", "b", "c", "d", "e"], [""]):
        with pytest.raises(ValidationError):
            ModalityAnswer.model_validate({"alternatives": bad})


def test_transport_spec_defaults_and_bounds():
    spec = TransportSpec.model_validate(
        {
            "object_keypoint": "Peg.head",
            "target_keypoint": "Hole.centroid",
            "approach_axis": "Hole.insertion_axis",
        }
    )
    assert spec.aligned_axes == [] and spec.offset == 0.0
    pair = ["Peg.major_axis", "Hole.insertion_axis"]
    with pytest.raises(ValidationError):
        TransportSpec.model_validate({**spec.model_dump(), "aligned_axes": [pair, pair]})
    with pytest.raises(ValidationError):
        TransportSpec.model_validate({**spec.model_dump(), "aligned_axes": [pair] * 3})
    with pytest.raises(ValidationError):
        TransportSpec.model_validate({**spec.model_dump(), "offset": 3.0})
    for offset in ("0.1", False):  # text or a bool is no number, whatever pydantic would make of it
        with pytest.raises(ValidationError, match="valid number"):
            TransportSpec.model_validate({**spec.model_dump(), "offset": offset})
    assert TransportSpec.model_validate({**spec.model_dump(), "offset": 0}).offset == 0.0
    for pairs in (
        [["Peg.major_axis", "ABSOLUTE_VERTICAL"], ["-Peg.major_axis", "WORLD_X"]],
        [["Peg.major_axis", "ABSOLUTE_VERTICAL"], ["Peg.z_axis", "ABSOLUTE_DOWN"]],
    ):
        with pytest.raises(ValidationError, match="axes on different lines"):
            TransportSpec.model_validate({**spec.model_dump(), "aligned_axes": pairs})


# --- scene validation ----------------------------------------------------------------------------


def test_valid_specs_have_no_problems():
    assert task_plan_problems(PEG, [PICK_PEG, INSERT]) == []
    assert (
        pick_spec_problems(
            PEG,
            PICK_PEG,
            PickSpec(position="Peg.end", z_axis="ABSOLUTE_VERTICAL", x_axis="Peg.major_axis"),
        )
        == []
    )
    spec = TransportSpec(
        object_keypoint="Peg.head",
        target_keypoint="Hole.centroid",
        aligned_axes=[("Peg.major_axis", "Hole.insertion_axis")],
        approach_axis="Hole.insertion_axis",
    )
    assert transport_spec_problems(PEG, INSERT, spec) == []


def test_an_unknown_name_with_a_look_alike_letter_shows_it_escaped():
    problems = object_problem(PEG, "P\u0435g", "step 1")  # a Cyrillic e
    assert problems == ["step 1: unknown object 'P\\u0435g'; objects are Peg, Hole"]


@pytest.mark.parametrize(
    ("spec", "words"),
    [
        ({"position": "Drawer.handle"}, "unknown object 'Drawer'"),
        ({"position": "Peg.tip"}, "no keypoint 'tip'; its keypoints are centroid, head, end"),
        ({"position": "Hole.centroid"}, "must be a keypoint of Peg"),
        ({"position": "centroid"}, "not of the form Object.keypoint"),
        ({"position": "Peg.head", "z_axis": "Peg.up"}, "Peg has no axis 'up'"),
        ({"position": "Peg.head", "x_axis": "SIDEWAYS"}, "neither a world axis"),
        (
            {"position": "Peg.head", "z_axis": "ABSOLUTE_VERTICAL", "x_axis": "ABSOLUTE_DOWN"},
            "z_axis ABSOLUTE_VERTICAL and x_axis ABSOLUTE_DOWN lie on one line",
        ),
        (
            {"position": "Peg.head", "z_axis": "Peg.major_axis", "x_axis": "-Peg.major_axis"},
            "lie on one line; the gripper's axes must be perpendicular",
        ),
    ],
)
def test_pick_spec_scene_errors(spec, words):
    problems = pick_spec_problems(PEG, PICK_PEG, PickSpec.model_validate(spec))
    assert len(problems) == 1 and words in problems[0]


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"target_keypoint": "Peg.end"}, "must be a keypoint of Hole"),
        (
            {"aligned_axes": [["ABSOLUTE_VERTICAL", "Hole.z_axis"]]},
            "is a world axis; name an axis of Peg",
        ),
        ({"aligned_axes": [["Hole.z_axis", "Hole.z_axis"]]}, "must be an axis of Peg"),
        (
            {"aligned_axes": [["Peg.major_axis", "Peg.z_axis"]]},
            "must be an axis of Hole or a world axis",
        ),
        ({"approach_axis": "Peg.major_axis"}, "must be an axis of Hole or a world axis"),
        ({"approach_axis": "DEFAULT"}, "DEFAULT is not allowed"),
        ({"approach_axis": "-DEFAULT"}, "a minus reverses a world or object axis, once"),
        ({"approach_axis": "--WORLD_X"}, "a minus reverses a world or object axis, once"),
        ({"aligned_axes": [["-Peg.major_axis", "-Peg.z_axis"]]}, "must be an axis of Hole"),
    ],
)
def test_transport_spec_scene_errors(change, words):
    base = {
        "object_keypoint": "Peg.head",
        "target_keypoint": "Hole.centroid",
        "approach_axis": "Hole.insertion_axis",
    }
    problems = transport_spec_problems(
        PEG, INSERT, TransportSpec.model_validate({**base, **change})
    )
    assert len(problems) == 1 and words in problems[0], problems


def test_a_leading_minus_reverses_an_axis_reference():
    from lgrl.envs.scene import resolve_axis

    spec = TransportSpec(
        object_keypoint="Peg.head",
        target_keypoint="Hole.centroid",
        aligned_axes=[("-Peg.major_axis", "-Hole.insertion_axis")],
        approach_axis="-WORLD_X",
    )
    assert transport_spec_problems(PEG, INSERT, spec) == []
    towards_robot = resolve_axis({}, "-WORLD_X", 2, torch.device("cpu"))
    assert towards_robot.tolist() == [[-1.0, 0.0, 0.0]] * 2


def test_task_plan_order_is_checked():
    stack = scene_for_task("StackCube-v1")
    pick_a, pick_b = PickCall(name="pick", object="CubeA"), PickCall(name="pick", object="CubeB")
    move_a = TransportCall(name="transport", object="CubeA", target="CubeB", mode="DEFAULT")
    place_a = TransportCall(name="transport", object="CubeA", target="CubeB", mode="PLACE")
    assert "not held" in " ".join(task_plan_problems(stack, [move_a]))
    assert "still holds CubeA" in " ".join(task_plan_problems(stack, [pick_a, move_a, pick_b]))
    assert task_plan_problems(stack, [pick_a, place_a]) == []
    # CubeB is the base of the stack: its role forbids picking it, and the message says so.
    (problem,) = task_plan_problems(stack, [pick_a, place_a, pick_b])
    assert "CubeB has the role 'movable' and cannot be picked" in problem
    onto_itself = TransportCall(name="transport", object="CubeA", target="CubeA")
    assert "onto itself" in " ".join(task_plan_problems(stack, [pick_a, onto_itself]))
    assert "unknown object 'Drawer'" in " ".join(
        task_plan_problems(stack, [PickCall(name="pick", object="Drawer")])
    )


# --- shipped plans -------------------------------------------------------------------------------


@pytest.mark.parametrize("task_id", task_ids())
def test_shipped_plans_validate_and_round_trip(task_id):
    plan = load_plan(task_id)
    assert plan.task == task_id
    assert plan.provenance.source == "reference" and plan.provenance.author == "lgrl developers"
    assert plan_problems(scene_for_task(task_id), plan) == []
    # The planners' exact format: a stored plan reads back equal, and the built-in tasks' files
    # are byte for byte what saving gives (a task file may hold its plan as a dict instead).
    assert Plan.model_validate_json(plan_to_json(plan)) == plan
    if shipped_plan_path(task_id).exists():
        assert plan_to_json(plan) == shipped_plan_path(task_id).read_text()


def test_shipped_plan_contents():
    peg = load_plan("PegInsertionSide-v1")
    pick, insert = peg.primitives
    assert [a.spec.position for a in pick.alternatives] == ["Peg.near_head", "Peg.near_end"]
    assert insert.mode is TransportMode.INSERT
    spec = insert.alternatives[0].spec
    assert (spec.object_keypoint, spec.target_keypoint) == ("Peg.head", "Hole.centroid")
    assert spec.aligned_axes[0] == ("Peg.major_axis", "Hole.insertion_axis")
    assert spec.approach_axis == "Hole.insertion_axis"

    stack = load_plan("StackCube-v1").primitives[1]
    assert stack.mode is TransportMode.PLACE
    assert (
        stack.alternatives[0].spec.object_keypoint,
        stack.alternatives[0].spec.target_keypoint,
    ) == ("CubeA.bottom", "CubeB.top")
    assert stack.alternatives[0].spec.approach_axis == "ABSOLUTE_VERTICAL"

    cube_pick, cube_move = load_plan("PickCube-v1").primitives
    assert cube_pick.alternatives[0].spec.x_axis == "DEFAULT"
    assert cube_move.mode is TransportMode.DEFAULT
    assert cube_move.alternatives[0].spec.target_keypoint == "Goal.centroid"


def _shipped(task_id: str) -> dict:
    return json.loads(shipped_plan_path(task_id).read_text())


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ("{not json", "is not JSON"),
        ("[]", "is not a valid plan"),
        (
            json.dumps({**_shipped("PickCube-v1"), "primitives": []}),
            "is not a valid plan: primitives",
        ),
        (
            json.dumps(_shipped("PickCube-v1")).replace("Cube.centroid", "Cube.corner", 1),
            "no keypoint 'corner'",
        ),
        (json.dumps({**_shipped("PickCube-v1"), "task": "Nope-v1"}), "unknown task 'Nope-v1'"),
        ("[" * 100_000 + "]" * 100_000, "is not usable JSON: nested too deeply"),
        (" " * 1_000_001, "is longer than 1000000 characters: not a plan"),
    ],
)
def test_malformed_plan_files_fail_with_one_line(tmp_path, content, words):
    path = tmp_path / "plan.json"
    path.write_text(content)
    with pytest.raises((PlanFileError, UnknownTaskError)) as info:
        load_plan(path)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_plan_for_another_scene_is_rejected(tmp_path):
    path = tmp_path / "plan.json"
    path.write_text(shipped_plan_path("PickCube-v1").read_text())
    with pytest.raises(PlanFileError, match="the plan is for task 'PickCube-v1'"):
        load_plan(path, scene=PEG)


def test_missing_plan_file_and_unknown_task():
    with pytest.raises(PlanFileError, match="does not exist"):
        load_plan("/nonexistent/plan.json")
    with pytest.raises(UnknownTaskError, match="known tasks"):
        load_plan("NoSuchTask-v1")
