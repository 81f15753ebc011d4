"""``--llm local``: lgrl's requests as llama.cpp's in-process chat completions (issue 21, item 3).

These tests put a fake ``llama_cpp`` module in place, so they check the mapping (schema, roles,
token limit, usage, deadline, model files) without loading a model; the tests marked
``real_llm`` run the real one.
"""

from __future__ import annotations

import sys
import time
import types
from pathlib import Path
from typing import Any

import pytest

from lgrl.llm.client import ChatRequest
from lgrl.llm.errors import LLMConfigError, LLMDeadlineError, LLMTruncatedError
from lgrl.llm.local import LocalLlamaBackend, model_file, model_id
from lgrl.llm.structured import ResponseSchema


class FakeLlama:
    """Records each call; answers ``reply`` with ``finish_reason``, calling the logits
    processors once per 'token' as llama.cpp does."""

    reply = '{"ok": true}'
    finish_reason = "stop"
    tokens = 3

    def __init__(self, **kwargs: Any):
        self.kwargs = kwargs
        self.calls: list[dict[str, Any]] = []

    def create_chat_completion(self, **kwargs: Any) -> dict[str, Any]:
        self.calls.append(kwargs)
        for processor in kwargs.get("logits_processor") or []:
            for _ in range(self.tokens):
                processor([], [0.0])
        return {
            "choices": [{"message": {"content": self.reply}, "finish_reason": self.finish_reason}],
            "usage": {"prompt_tokens": 11, "completion_tokens": self.tokens},
        }


@pytest.fixture
def gguf(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.gguf"
    path.write_bytes(b"GGUF" + b"\0" * 60)
    return path


@pytest.fixture
def backend(monkeypatch: pytest.MonkeyPatch, gguf: Path) -> LocalLlamaBackend:
    fake = types.ModuleType("llama_cpp")
    fake.Llama = FakeLlama  # type: ignore[attr-defined]
    fake.LogitsProcessorList = list  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "llama_cpp", fake)
    return LocalLlamaBackend(gguf)


def calls(backend: LocalLlamaBackend) -> list[dict[str, Any]]:
    fake: Any = backend._llm
    return list(fake.calls)


def test_a_schema_goes_as_llama_cpp_json_mode_and_roles_it_knows(
    backend: LocalLlamaBackend,
) -> None:
    schema = ResponseSchema.of(
        "answer", {"type": "object", "properties": {"ok": {"type": "boolean"}}}
    )
    request = ChatRequest.build(
        backend.model,
        [{"role": "developer", "content": "be brief"}, {"role": "user", "content": "go"}],
        max_tokens=64,
        response_schema=schema,
    )
    assert backend.complete(request) == '{"ok": true}'
    (call,) = calls(backend)
    assert call["response_format"] == {"type": "json_object", "schema": schema.schema}
    assert [m["role"] for m in call["messages"]] == ["system", "user"]
    assert call["max_tokens"] == 64 and call["temperature"] == 0.0
    assert call["repeat_penalty"] == 1.1  # the server's default, so both answer alike
    assert backend.structured_form == "json_object_schema"
    assert backend.last_usage is not None
    assert (backend.last_usage.prompt_tokens, backend.last_usage.completion_tokens) == (11, 3)


def test_no_schema_sends_no_response_format(backend: LocalLlamaBackend) -> None:
    backend.complete(ChatRequest.build("m", [{"role": "user", "content": "go"}]))
    assert "response_format" not in calls(backend)[0] and backend.structured_form is None


def test_an_answer_cut_at_the_token_limit_is_not_returned(backend: LocalLlamaBackend) -> None:
    fake: Any = backend._llm
    fake.finish_reason, fake.reply = "length", '{"ok": tr'
    with pytest.raises(LLMTruncatedError, match="cut off at its token limit of 5") as cut:
        backend.complete(ChatRequest.build("m", [{"role": "user", "content": "go"}], max_tokens=5))
    assert cut.value.partial == '{"ok": tr'
    # A cut-off answer was paid for: its tokens are counted like any other answer's.
    assert cut.value.tokens == (11, 3)
    assert backend.last_usage is not None and backend.last_usage.completion_tokens == 3


def test_generation_stops_at_the_deadline(backend: LocalLlamaBackend) -> None:
    request = ChatRequest.build(
        "m", [{"role": "user", "content": "go"}], deadline=time.monotonic() - 1.0
    )
    with pytest.raises(LLMDeadlineError, match="no answer from the local model tiny.gguf in time"):
        backend.complete(request)


def test_a_missing_or_foreign_model_file_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(LLMConfigError, match="no model file .*give --model FILE.gguf"):
        model_file(str(tmp_path / "absent.gguf"))
    text = tmp_path / "notes.gguf"
    text.write_text("not a model")
    with pytest.raises(LLMConfigError, match="is not a GGUF model file"):
        model_file(str(text))


def test_the_model_name_in_cache_keys_follows_the_file_content(tmp_path: Path) -> None:
    first, second = tmp_path / "a" / "m.gguf", tmp_path / "b" / "m.gguf"
    for path, body in ((first, b"GGUF1"), (second, b"GGUF2")):
        path.parent.mkdir()
        path.write_bytes(body)
    assert model_id(first).startswith("m.gguf@sha256:")
    assert model_id(first) != model_id(second)


def test_without_llama_cpp_the_error_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch, gguf: Path
) -> None:
    monkeypatch.setitem(sys.modules, "llama_cpp", None)  # import raises ImportError
    with pytest.raises(
        LLMConfigError, match="needs llama-cpp-python.*pip install llama-cpp-python==0.3.38"
    ):
        LocalLlamaBackend(gguf)
