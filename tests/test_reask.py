"""The re-ask loop every LLM generator runs: what the model is told and what the user reads
(a cut-off answer, answers replayed from the cache, a deadline)."""

from __future__ import annotations

import time

import pytest

from lgrl.llm import CachedChat, ChatRequest, DiskCache
from lgrl.llm.client import ChatBackend
from lgrl.llm.errors import LLMTruncatedError
from lgrl.llm.reask import ask_until_accepted, deadline_after, past_deadline
from test_llm_cache import CountingBackend


class CutOffBackend:
    """Every answer ends at the token limit; records what it was asked."""

    def __init__(self) -> None:
        self.requests: list[ChatRequest] = []

    def complete(self, request: ChatRequest) -> str:
        self.requests.append(request)
        raise LLMTruncatedError("cut off", partial='{"a": [1, 2', max_tokens=8)


def give_up_message(chat: ChatBackend, attempts: int = 2) -> str:
    """The error of a re-ask loop that accepts only an integer and never gets one."""
    with pytest.raises(ValueError) as info:
        ask_until_accepted(
            chat,
            lambda messages: ChatRequest.build("m", messages),
            [{"role": "user", "content": "a number, please"}],
            int,
            lambda problem: [{"role": "user", "content": f"problem: {problem}"}],
            attempts,
            is_problem=lambda err: isinstance(err, ValueError),
            give_up=lambda problem: ValueError(f"gave up: {problem}"),
        )
    return str(info.value)


def test_a_cut_off_answer_tells_the_model_to_answer_shorter_and_the_user_what_happened():
    backend = CutOffBackend()
    message = give_up_message(backend)
    told = backend.requests[1].messages
    assert told[-2] == ("assistant", '{"a": [1, 2')  # the partial answer, never parsed
    assert told[-1][1].startswith("problem: your answer was cut off at the length limit of 8")
    assert "answer again, shorter" in told[-1][1]
    assert message == (
        "gave up: the answer was cut off at the length limit of 8 tokens before it ended"
    )


def test_a_failure_replayed_from_the_cache_says_so_and_how_to_ask_again(tmp_path):
    """A re-ask loop that gives up on cached answers names the cache and --refresh: the LLM
    was not asked again, so asking again may well go otherwise."""
    backend = CountingBackend()
    cache = DiskCache(tmp_path)
    first = give_up_message(CachedChat(backend, cache))
    assert backend.calls == 2 and "LLM cache" not in first
    again = give_up_message(CachedChat(backend, cache))
    assert backend.calls == 2
    assert again.endswith(
        "(2 of the 2 answers came from the LLM cache; --refresh asks the LLM again)"
    )


def test_a_deadline_is_positive_and_counts_from_the_given_start():
    assert deadline_after(None) is None
    assert deadline_after(2.5, started=100.0) == 102.5
    assert abs(deadline_after(1.0) - (time.monotonic() + 1.0)) < 0.5  # type: ignore[operator]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="a deadline must be > 0 s"):
            deadline_after(bad)


def test_past_deadline_names_what_where_and_why():
    late = past_deadline(RuntimeError, "planning", 3.0, at="the task planner")
    assert str(late("no JSON")) == (
        "planning ran past its deadline of 3 s at the task planner (no JSON)"
    )
    assert str(past_deadline(RuntimeError, "writing", 0.5)("")) == (
        "writing ran past its deadline of 0.5 s"
    )
