"""Ask, check the answer, and re-ask with the problem: the loop every LLM-code generator runs.

An LLM answer is untrusted until ``accept`` returns; what ``accept`` raises and ``is_problem``
accepts as the answer's fault goes back to the model as one line, at most ``max_attempts`` times
in all; after the last, ``give_up`` turns the last problem into the caller's own error. Anything
else (a bad request, a broken sandbox) propagates at once: re-asking cannot fix it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

from lgrl.llm.client import ChatBackend, ChatRequest

T = TypeVar("T")
Messages = list[dict[str, str]]


def request_builder(
    model: str, temperature: float, max_tokens: int | None, prompt_version: str
) -> Callable[[Messages], ChatRequest]:
    """The requests of one conversation: same model and sampling, growing history."""

    def build(history: Messages) -> ChatRequest:
        return ChatRequest.build(
            model, history, temperature=temperature, max_tokens=max_tokens,
            prompt_version=prompt_version,
        )  # fmt: skip

    return build


def ask_until_accepted(
    chat: ChatBackend,
    request: Callable[[Messages], ChatRequest],
    messages: Messages,
    accept: Callable[[str], T],
    reask: Callable[[str], Messages],
    max_attempts: int,
    is_problem: Callable[[Exception], bool],
    give_up: Callable[[str], Exception],
) -> tuple[T, int]:
    """The first accepted value and the attempt (1-based) that gave it; raises
    ``give_up(last problem)`` when no attempt was accepted."""
    problem = ""
    for attempt in range(1, max_attempts + 1):
        reply = chat.complete(request(messages))
        try:
            return accept(reply), attempt
        except Exception as err:
            if not is_problem(err):
                raise
            problem = str(err)
        messages = [*messages, {"role": "assistant", "content": reply}, *reask(problem)]
    raise give_up(problem) from None
