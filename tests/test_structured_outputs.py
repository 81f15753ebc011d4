"""Structured outputs: each planner sends its answer's schema with the scene's names as enums, in
the form the server takes (falling back when a server refuses one, remembered for the run)."""

from __future__ import annotations

import json

import pytest

from lgrl.llm import CachedChat, CacheMode, ChatRequest, OpenAIChatBackend, RetryPolicy
from lgrl.llm.structured import FORMS, ResponseSchema, is_format_refusal, request_params
from lgrl.planning import LLMPlanner, load_plan
from lgrl.planning.store import scene_for_task
from llm_server import FakeLLMServer, Reply, Request, ScriptedPlanners

KEY = "sk-structured-secret"
#: What llama-cpp-python's server 0.3.x answers to OpenAI's json_schema form (measured).
LLAMA_CPP_REFUSAL = "response_format.type must be 'text' or 'json_object' (got 'json_schema')"


def _form(request: Request) -> str:
    """Which structured-output form a request used."""
    response_format = request.body.get("response_format")
    if response_format is None:
        return "ollama_format" if "format" in request.body else "prompt"
    if response_format["type"] == "json_schema":
        return "json_schema"
    return "json_object_schema" if "schema" in response_format else "json_object"


class LlamaCppLike:
    """Plays the planners, but refuses the forms a llama.cpp server refuses (and, with
    ``refuse_all``, every form that sends a schema or JSON mode)."""

    def __init__(self, planners: ScriptedPlanners, refuse_all: bool = False):
        self.planners = planners
        self.refuse_all = refuse_all

    def __call__(self, request: Request) -> Reply | str:
        form = _form(request)
        if form == "json_schema" or (self.refuse_all and form != "prompt"):
            return Reply.error(500, LLAMA_CPP_REFUSAL if form == "json_schema" else "bad format")
        return self.planners(request)


def _planner(
    server: FakeLLMServer, structured: bool = True
) -> tuple[LLMPlanner, OpenAIChatBackend]:
    backend = OpenAIChatBackend(api_key=KEY, base_url=server.base_url, retry=RetryPolicy(0))
    chat = CachedChat(backend, None, CacheMode.OFF)
    return LLMPlanner(chat, model="fake-model", structured=structured), backend


def test_a_refused_form_falls_back_and_the_working_one_is_kept_for_the_run() -> None:
    reference = load_plan("StackCube-v1")
    with FakeLLMServer(LlamaCppLike(ScriptedPlanners(reference))) as server:
        planner, backend = _planner(server)
        plan = planner.plan(scene_for_task("StackCube-v1"))
    assert plan.primitives[0].object == "CubeA"
    forms = [_form(r) for r in server.requests]
    # One refusal, then every request in the llama.cpp server's own form.
    assert forms[0] == "json_schema" and set(forms[1:]) == {"json_object_schema"}
    assert backend.structured_form == "json_object_schema"
    assert backend.requests == len(server.requests)


def test_a_server_that_takes_no_form_is_asked_by_the_prompt_alone() -> None:
    reference = load_plan("PickCube-v1")
    with FakeLLMServer(LlamaCppLike(ScriptedPlanners(reference), refuse_all=True)) as server:
        planner, backend = _planner(server)
        planner.plan(scene_for_task("PickCube-v1"))
    forms = [_form(r) for r in server.requests]
    assert forms[: len(FORMS)] == list(FORMS)  # each form once, in order
    assert set(forms[len(FORMS) :]) == {"prompt"}
    assert backend.structured_form == "prompt"


def test_schemas_name_only_what_the_scene_has_and_roles_allow() -> None:
    reference = load_plan("StackCube-v1")
    with FakeLLMServer(ScriptedPlanners(reference)) as server:
        _planner(server)[0].plan(scene_for_task("StackCube-v1"))
    by_planner = {r.planner(): r.body["response_format"]["json_schema"] for r in server.requests}
    task = by_planner["task"]["schema"]
    pick, transport = task["properties"]["primitives"]["items"]["anyOf"]
    assert pick["properties"]["object"]["enum"] == ["CubeA"]  # CubeB is movable, not graspable
    assert transport["properties"]["target"]["enum"] == ["CubeA", "CubeB"]
    spec = by_planner["transport"]["schema"]["properties"]
    assert spec["target_keypoint"]["enum"] == ["CubeB.centroid", "CubeB.top", "CubeB.bottom"]
    assert "CubeA.z_axis" not in spec["approach_axis"]["enum"]  # the target's axes or the world's
    assert "-WORLD_X" in spec["approach_axis"]["enum"]
    assert "reasoning" in by_planner["modality"]["schema"]["properties"]


def test_structured_outputs_off_sends_no_schema() -> None:
    reference = load_plan("PickCube-v1")
    with FakeLLMServer(ScriptedPlanners(reference)) as server:
        planner, backend = _planner(server, structured=False)
        planner.plan(scene_for_task("PickCube-v1"))
    assert all(_form(r) == "prompt" for r in server.requests)
    assert backend.structured_form is None


def test_a_schema_changes_the_cache_key_and_other_errors_are_not_refusals() -> None:
    schema = ResponseSchema.of("answer", {"type": "object"})
    plain = ChatRequest.build("m", [{"role": "user", "content": "hi"}])
    shaped = ChatRequest.build("m", [{"role": "user", "content": "hi"}], response_schema=schema)
    assert "response_schema" not in plain.to_dict()  # earlier cache keys stay valid
    assert shaped.to_dict()["response_schema"]["schema"] == {"type": "object"}
    assert is_format_refusal(500, LLAMA_CPP_REFUSAL)
    assert is_format_refusal(400, "Unrecognized request argument supplied: format")
    assert not is_format_refusal(500, "internal server error")
    assert not is_format_refusal(None, "response_format")
    with pytest.raises(ValueError, match="unknown structured-output form"):
        request_params("yaml", schema)


def test_the_sent_schemas_have_no_string_length_bounds() -> None:
    # llama.cpp's grammar needs one nested rule per character of a length bound; a description's
    # 300 broke its depth limit, and its server. The bounds are still checked on the answer.
    with FakeLLMServer(ScriptedPlanners(load_plan("PickCube-v1"))) as server:
        planner, _ = _planner(server)
        planner.plan(scene_for_task("PickCube-v1"))
    sent = [json.dumps(r.body["response_format"]) for r in server.requests]
    assert sent and all("minLength" not in s and "maxLength" not in s for s in sent)
    named = ResponseSchema.of(
        "answer",
        {"properties": {"maxLength": {"type": "string", "maxLength": 3}}, "minLength": 1},
    )
    assert named.schema == {"properties": {"maxLength": {"type": "string"}}}


def test_a_hanging_server_ends_in_one_line_within_the_deadline(tmp_path, monkeypatch) -> None:
    """With ``--deadline 10`` a server that never answers ends planning in one line within 15 s
    (the client's own timeout, 120 s, and its retries would take minutes), and the wait is
    reported while the call is in flight."""
    import time

    from cli_helpers import error_lines, run_lgrl

    monkeypatch.setenv("LGRL_LLM_API_KEY", KEY)
    with FakeLLMServer([Reply(content="{}", delay_s=60.0)]) as server:
        started = time.monotonic()
        proc = run_lgrl(
            "plan", "PickCube-v1", "--llm", "openai", "--base-url", server.base_url,
            "--cache", "off", "--deadline", "10", timeout=60,
        )  # fmt: skip
        elapsed = time.monotonic() - started
    assert proc.returncode == 2 and elapsed < 15.0, (elapsed, proc.stderr)
    errors = [line for line in error_lines(proc) if "is waiting for the LLM" not in line]
    assert len(errors) == 1 and "deadline of 10 s at the task planner" in errors[0], errors
    assert KEY not in proc.stderr


def test_the_planner_reports_its_wait_and_stops_at_the_deadline() -> None:
    from lgrl.planning import PlanningError

    waits: list[tuple[str, float]] = []
    with FakeLLMServer([Reply(content="{}", delay_s=30.0)]) as server:
        backend = OpenAIChatBackend(api_key=KEY, base_url=server.base_url, retry=RetryPolicy(3))
        planner = LLMPlanner(
            CachedChat(backend, None, CacheMode.OFF),
            model="fake-model",
            deadline_s=2.0,
            on_wait=lambda title, waited: waits.append((title, waited)),
            wait_report_s=0.5,
        )
        with pytest.raises(PlanningError, match="deadline of 2 s at the task planner"):
            planner.plan(scene_for_task("PickCube-v1"))
    assert server.count == 1  # no retry once the deadline has passed
    assert len(waits) >= 2 and waits[0][0] == "task planner" and waits[-1][1] < 2.5


def test_a_deadline_reached_while_waiting_keeps_the_last_answers_problem() -> None:
    from lgrl.planning import PlanningError

    replies = [Reply(content='{"primitives": []}'), Reply(content="{}", delay_s=30.0)]
    with FakeLLMServer(replies) as server:
        backend = OpenAIChatBackend(api_key=KEY, base_url=server.base_url, retry=RetryPolicy(3))
        planner = LLMPlanner(CachedChat(backend, None, CacheMode.OFF), "fake-model", deadline_s=2.0)
        with pytest.raises(PlanningError, match="deadline of 2 s") as info:
            planner.plan(scene_for_task("PickCube-v1"))
    assert "last problem: the JSON does not match the required format" in str(info.value)


def _cut_off(content: str) -> Reply:
    """A chat completion the server ended at its token limit."""
    import json

    from llm_server import completion

    body = completion(content)
    body["choices"][0]["finish_reason"] = "length"
    return Reply(body=json.dumps(body).encode())


def test_an_answer_cut_off_at_the_token_limit_is_reasked_not_parsed(tmp_path) -> None:
    import json

    from lgrl.llm import DiskCache

    reference = load_plan("PickCube-v1")
    planners = ScriptedPlanners(reference)
    # Cut off after its first primitive, the task plan would still parse (a plan of one pick).
    cut = '{"primitives": [{"name": "pick", "object": "Cube"}]'

    def responder(request: Request) -> Reply | str:
        if request.planner() == "task" and len(request.messages) == 2:
            return _cut_off(cut)
        return planners(request)

    with FakeLLMServer(responder) as server:
        backend = OpenAIChatBackend(api_key=KEY, base_url=server.base_url, retry=RetryPolicy(0))
        chat = CachedChat(backend, DiskCache(tmp_path), CacheMode.USE)
        plan = LLMPlanner(chat, model="fake-model", max_tokens=16).plan(
            scene_for_task("PickCube-v1")
        )
    assert [s.name for s in plan.primitives] == ["pick", "transport"]
    second = server.requests[1]
    assert second.planner() == "task" and second.messages[-2]["content"] == cut
    assert "cut off at the length limit of 16 tokens" in second.messages[-1]["content"]
    entries = [json.loads(p.read_text()) for p in tmp_path.glob("*/*.json")]
    assert len(entries) == len(server.requests) - 1  # the cut-off answer is not cached
    assert all(e["usage"]["prompt_tokens"] == 1 and e["usage"]["seconds"] >= 0 for e in entries)
    assert KEY not in json.dumps(entries)
    # Every answer was paid for, the cut-off one too (1 token each from the fake server).
    assert chat.stats.completion_tokens == len(server.requests) == len(entries) + 1


def test_a_command_called_in_process_starts_its_own_deadline_clock() -> None:
    import time

    from lgrl.cli import main as cli

    cli.command_start()  # whatever ran before in this process
    before = time.monotonic()
    assert cli.command_start() >= before  # a later call: now, not the process's import
