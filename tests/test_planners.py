"""Algorithm 1 end to end: the real client against a scripted server that plays the four planners."""

from __future__ import annotations

import json

import pytest

from lgrl.envs.registry import task_ids
from lgrl.llm import CachedChat, CacheMode, DiskCache, OpenAIChatBackend, RetryPolicy
from lgrl.planning import LLMPlanner, Plan, PlanningError, load_plan
from lgrl.planning.plan import TaskPlanAnswer
from lgrl.planning.planners import PROMPTS
from lgrl.planning.schemas import ModalityAnswer
from lgrl.planning.store import scene_for_task
from lgrl.planning.templates import load_prompt
from lgrl.primitives.pick import PickSpec
from lgrl.primitives.registry import get_primitive
from lgrl.primitives.transport import TransportSpec
from llm_server import PLANNER_MARKERS, FakeLLMServer, ScriptedPlanners

KEY = "sk-planner-secret-42"


def planner_for(server: FakeLLMServer, cache_dir=None, mode=CacheMode.OFF) -> LLMPlanner:
    backend = OpenAIChatBackend(api_key=KEY, base_url=server.base_url, retry=RetryPolicy(0))
    cache = DiskCache(cache_dir) if cache_dir else None
    return LLMPlanner(CachedChat(backend, cache, mode), model="fake-model")


def expected_calls(plan: Plan) -> int:
    return 1 + len(plan.primitives) + sum(len(s.alternatives) for s in plan.primitives)


@pytest.mark.parametrize("task_id", task_ids())
def test_full_run_makes_1_plus_n_plus_sum_m_calls(task_id):
    reference = load_plan(task_id)
    with FakeLLMServer(ScriptedPlanners(reference)) as server:
        plan = planner_for(server).plan(scene_for_task(task_id))
    assert server.count == expected_calls(reference)
    order = ["task"]
    for step in reference.primitives:
        order += ["modality"] + [step.name] * len(step.alternatives)
    assert [r.planner() for r in server.requests] == order
    assert plan.to_json_dict()["primitives"] == reference.to_json_dict()["primitives"]
    assert plan.task == task_id and plan.instruction == reference.instruction


def test_peg_run_counts_six_and_records_provenance():
    reference = load_plan("PegInsertionSide-v1")
    with FakeLLMServer(ScriptedPlanners(reference)) as server:
        plan = planner_for(server).plan(scene_for_task("PegInsertionSide-v1"))
    assert server.count == 1 + 2 + (2 + 1) == 6
    assert len(plan.primitives[0].alternatives) == 2
    prov = plan.provenance.model_dump()
    assert prov["source"] == "llm" and prov["model"] == "fake-model" and prov["date"]
    assert set(prov["prompts"]) == {"task", "modality", "pick", "transport"}


def test_second_run_is_served_by_the_cache(tmp_path):
    reference = load_plan("PegInsertionSide-v1")
    scene = scene_for_task("PegInsertionSide-v1")
    with FakeLLMServer(ScriptedPlanners(reference)) as server:
        first = planner_for(server, tmp_path, CacheMode.USE)
        first.plan(scene)
        second = planner_for(server, tmp_path, CacheMode.USE)
        again = second.plan(scene)
    assert server.count == 6
    assert (second.chat.stats.calls, second.chat.stats.hits) == (6, 6)
    assert again.to_json_dict()["primitives"] == reference.to_json_dict()["primitives"]
    assert all(KEY not in p.read_text() for p in tmp_path.rglob("*.json"))


@pytest.mark.parametrize(
    "wrap",
    [
        lambda s: f"```json\n{s}\n```",
        lambda s: f"Sure! Here is the answer you asked for: {s} Let me know if you need more.",
    ],
    ids=["fenced", "prose"],
)
def test_fenced_and_prose_answers_are_parsed(wrap):
    reference = load_plan("StackCube-v1")
    with FakeLLMServer(ScriptedPlanners(reference, wrap=wrap)) as server:
        plan = planner_for(server).plan(scene_for_task("StackCube-v1"))
    assert server.count == expected_calls(reference)
    assert plan.to_json_dict()["primitives"] == reference.to_json_dict()["primitives"]


def test_invalid_json_is_reasked_with_the_problem():
    reference = load_plan("PickCube-v1")
    script = ScriptedPlanners(reference, overrides={"task": ['{"primitives": [{"name": "pick",']})
    with FakeLLMServer(script) as server:
        planner = planner_for(server)
        plan = planner.plan(scene_for_task("PickCube-v1"))
    assert server.count == expected_calls(reference) + 1
    assert (planner.queries, planner.calls, planner.reasks) == (server.count - 1, server.count, 1)
    reask = server.requests[1].messages
    assert reask[-2] == {"role": "assistant", "content": '{"primitives": [{"name": "pick",'}
    assert "could not be used: invalid JSON" in reask[-1]["content"]
    assert plan.to_json_dict()["primitives"] == reference.to_json_dict()["primitives"]


def test_schema_error_is_reasked_naming_the_field():
    reference = load_plan("PickCube-v1")
    script = ScriptedPlanners(reference, overrides={"pick": ['{"z_axis": "ABSOLUTE_VERTICAL"}']})
    with FakeLLMServer(script) as server:
        planner_for(server).plan(scene_for_task("PickCube-v1"))
    assert server.count == expected_calls(reference) + 1
    reasks = [r for r in server.requests if r.planner() == "pick" and len(r.messages) > 2]
    assert "position: Field required" in reasks[0].messages[-1]["content"]


def test_unknown_object_is_reasked_then_fails_clearly():
    bad = json.dumps({"primitives": [{"name": "pick", "object": "Drawer"}]})
    planner = None
    with FakeLLMServer([bad]) as server, pytest.raises(PlanningError) as info:
        planner = planner_for(server)
        planner.plan(scene_for_task("PegInsertionSide-v1"))
    assert server.count == 3  # first try + two re-asks
    assert planner is not None and (planner.queries, planner.reasks) == (1, 2)
    message = str(info.value)
    assert "task planner" in message and "3 attempt(s)" in message
    assert "unknown object 'Drawer'" in message and "Peg, Hole" in message
    assert "\n" not in message
    assert "unknown object 'Drawer'" in server.requests[2].messages[-1]["content"]


def test_custom_instruction_reaches_the_prompts():
    reference = load_plan("PickCube-v1")
    with FakeLLMServer(ScriptedPlanners(reference)) as server:
        plan = planner_for(server).plan(scene_for_task("PickCube-v1"), "Lift the cube to the goal.")
    assert plan.instruction == "Lift the cube to the goal."
    assert all('"Lift the cube to the goal."' in r.first_user_message() for r in server.requests)


def planner_prompt(planner: str):
    if planner in PROMPTS:
        return load_prompt(PROMPTS[planner])
    return get_primitive(planner).affordance_prompt()


@pytest.mark.parametrize("planner", ["task", "modality", "pick", "transport"])
def test_prompt_files_load_and_their_examples_are_valid_answers(planner):
    template = planner_prompt(planner)
    assert template.system.strip().startswith(PLANNER_MARKERS[planner])
    assert {"scene", "instruction"} <= template.placeholders()
    answer_type = {
        "task": TaskPlanAnswer,
        "modality": ModalityAnswer,
        "pick": PickSpec,
        "transport": TransportSpec,
    }[planner]
    lines = template.system.splitlines()
    examples = [json.loads(line) for line in lines if line.startswith('{"')]
    assert len(examples) >= 3
    for example in examples:
        assert example.pop("reasoning")
        answer_type.model_validate(example)


def test_templates_refuse_missing_or_unknown_values():
    template = load_prompt("reask")
    assert template.render(problem="bad")[-1]["content"].startswith("Your previous answer")
    with pytest.raises(KeyError):
        template.render()
    with pytest.raises(KeyError):
        template.render(problem="bad", extra="x")
