"""LLM-written ExploRLLM code policies: untrusted answers checked, re-asked, recorded as model output."""

from __future__ import annotations

import time

import pytest

from lgrl.explorllm.code_policy import CodePolicy, CodePolicyError, provenance, read_source
from lgrl.explorllm.generate import CodeGenerationError, CodeGenerator, trial_scene
from lgrl.explorllm.interpret import (
    InterpretError,
    LLMInterpreter,
    SceneLabels,
    TemplateInterpreter,
)
from lgrl.llm import CachedChat, CacheMode, OpenAIChatBackend, RetryPolicy
from llm_server import FakeLLMServer, Reply

KEY = "sk-explorllm-secret-3"
HIGH = """```python
def choose_action(state):
    if state.holding:
        return 1, int(state.targets[state.held])
    for i in range(len(state.targets)):
        if state.targets[i] >= 0:
            return 0, i
    return 0, 0
```"""
LOW = """Here is my idea.
```python
import numpy as np

def affordance(crop, primitive):
    return np.ones(crop.shape[1:]) + crop[3]
```"""
ESCAPE = "```python\nimport os\ndef choose_action(state):\n    return 0, 0\n```"
OUT_OF_RANGE = "```python\ndef choose_action(state):\n    return 0, 9\n```"


def _generator(server: FakeLLMServer, attempts: int = 3) -> CodeGenerator:
    backend = OpenAIChatBackend(api_key=KEY, base_url=server.base_url, retry=RetryPolicy(0))
    return CodeGenerator(
        CachedChat(backend, None, CacheMode.OFF), model="fake-model", max_attempts=attempts
    )


def test_bad_answers_are_re_asked_with_the_problem_then_accepted(tmp_path) -> None:
    replies = [ESCAPE, OUT_OF_RANGE, HIGH, "no code here", LOW, LOW]
    with FakeLLMServer(replies) as server:
        high, lows = _generator(server).generate_files("Put all letters", 2, tmp_path)
        asked = [r.messages[-1]["content"] for r in server.requests]
    assert "import of 'os' is not allowed" in asked[1]
    assert "out of range" in asked[2]
    assert "candidate 1" in server.requests[3].messages[-1]["content"]
    assert "no code block" in asked[4]
    assert "candidate 2" in server.requests[5].messages[-1]["content"]
    assert [p.name for p in lows] == ["low_level_1.py", "low_level_2.py"]
    text = read_source(str(high))
    assert provenance(text).startswith("MODEL OUTPUT, written by fake-model")
    with CodePolicy(text, read_source(str(lows[0])), 3, 0.06) as policy:
        step = policy.act(trial_scene())
    assert not bool(step.errors.any()) and int(step.discrete) == 1


def test_no_usable_answer_names_the_last_problem() -> None:
    with (
        FakeLLMServer([OUT_OF_RANGE]) as server,
        pytest.raises(CodeGenerationError, match="2 attempt.*out of range"),
    ):
        _generator(server, attempts=2).generate("high", "Put all letters")


def test_a_failed_generation_writes_no_code_folder(tmp_path) -> None:
    """The high-level function was accepted, the low-level one never: no folder of some files
    is left for a later run to mistake for a whole code policy."""
    with (
        FakeLLMServer([HIGH, "no code here"]) as server,
        pytest.raises(CodeGenerationError, match="low-level code in 2 attempt.*no code block"),
    ):
        _generator(server, attempts=2).generate_files("Put all letters", 1, tmp_path / "code")
    assert server.count == 3 and not (tmp_path / "code").exists()


def test_the_deadline_bounds_every_function_and_keeps_the_last_problem(tmp_path) -> None:
    first, then_hang = Reply("no code here"), Reply("no code here", delay_s=30.0)
    with FakeLLMServer(lambda request: then_hang if server.count > 1 else first) as server:
        generator = _generator(server, attempts=10)
        generator.deadline_s = 2.0
        with pytest.raises(CodeGenerationError) as info:
            generator.generate_files("Put all letters", 3, tmp_path / "code")
    assert server.count == 2  # not 10 attempts: the second answer would have come after 30 s
    message = str(info.value)
    assert message.startswith("writing the code policy ran past its deadline of 2 s")
    assert "no code block" in message and not (tmp_path / "code").exists()


LABELS = SceneLabels(("O", "T", "L"), ("red", "blue", "green"), ("blue", "green", "red"))


def test_template_reading_of_both_instruction_forms_and_refusal() -> None:
    reader = TemplateInterpreter()
    assert reader.moves("Pick the T and place it in the red bowl", LABELS) == [(1, 2)]
    assert reader.moves("Put all letters in the bowl of the corresponding color", LABELS) == [
        (0, 2), (1, 0), (2, 1),
    ]  # fmt: skip
    with pytest.raises(InterpretError, match="letter 'X' matches none"):
        reader.moves("Pick the X and place it in the red bowl", LABELS)
    with pytest.raises(InterpretError, match="without an LLM"):
        reader.moves("Stack the letters", LABELS)


def test_llm_reading_is_validated_against_the_scene_and_re_asked() -> None:
    replies = [
        '{"moves": [{"letter": "Q", "bowl": "red"}]}',  # no Q on the table
        "I think the O goes to green.",  # no JSON
        'Sure: {"moves": [{"letter": "O", "bowl": "green"}, {"letter": "L", "bowl": "blue"}]}',
    ]
    with FakeLLMServer(replies) as server:
        backend = OpenAIChatBackend(api_key=KEY, base_url=server.base_url, retry=RetryPolicy(0))
        reader = LLMInterpreter(CachedChat(backend, None, CacheMode.OFF), model="fake-model")
        moves = reader.moves("Put the O in the green bowl and the L in the blue one", LABELS)
        asked = [r.messages[-1]["content"] for r in server.requests]
    assert moves == [(0, 1), (2, 0)]
    assert "letter 'Q' matches none" in asked[1] and "JSON" in asked[2]
    assert "letter O (red)" in server.requests[0].messages[-1]["content"]


def test_train_option_llm_openai_writes_the_code_the_run_then_uses(tmp_path, monkeypatch) -> None:
    import argparse

    from lgrl.cli._explorllm import _generate_code
    from lgrl.explorllm.train import ExplorllmConfig

    monkeypatch.setenv("LGRL_LLM_API_KEY", KEY)
    cfg = ExplorllmConfig()
    with FakeLLMServer([HIGH, LOW, LOW]) as server:
        args = argparse.Namespace(
            llm="openai", base_url=server.base_url, model="fake-model", cache="off",
            refresh=False, cache_dir=None, timeout=10.0, max_retries=0, code_candidates=2,
            high_level=None, low_level=None, deadline=None, started=time.monotonic(),
        )  # fmt: skip
        _generate_code(args, cfg, tmp_path)
    assert cfg.high_level == str(tmp_path / "code" / "high_level.py")
    assert [p.rsplit("/", 1)[-1] for p in cfg.low_level] == ["low_level_1.py", "low_level_2.py"]
    assert "state.targets" in server.requests[0].messages[-1]["content"]
    for path in (cfg.high_level, *cfg.low_level):
        assert provenance(read_source(path)).startswith("MODEL OUTPUT")


def test_a_code_policy_path_that_is_a_folder_says_so(tmp_path) -> None:
    with pytest.raises(CodePolicyError, match="is a folder; give a .py file"):
        read_source(str(tmp_path))
