"""Ask, check the answer, and re-ask with the problem: the loop every LLM-code generator runs.

An LLM answer is untrusted until ``accept`` returns; what ``accept`` raises and ``is_problem``
accepts as the answer's fault goes back to the model as one line, at most ``max_attempts`` times
in all; after the last, ``give_up`` turns the last problem into the caller's own error. Anything
else (a bad request, a broken sandbox) propagates at once: re-asking cannot fix it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

from lgrl.llm.client import ChatBackend, ChatRequest
from lgrl.llm.errors import LLMDeadlineError, LLMTruncatedError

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


def truncation_problem(cut: LLMTruncatedError) -> str:
    """What the model is told when its answer was cut off at the token limit."""
    limit = f" of {cut.max_tokens} tokens" if cut.max_tokens else ""
    return (
        f"your answer was cut off at the length limit{limit} before it ended; answer again, "
        "shorter: the answer alone, with no text around it"
    )


def ask_until_accepted(
    chat: ChatBackend,
    request: Callable[[Messages], ChatRequest],
    messages: Messages,
    accept: Callable[[str], T],
    reask: Callable[[str], Messages],
    max_attempts: int,
    is_problem: Callable[[Exception], bool],
    give_up: Callable[[str], Exception],
    deadline: float | None = None,
    late: Callable[[str], Exception] | None = None,
) -> tuple[T, int]:
    """The first accepted value and the attempt (1-based) that gave it; raises
    ``give_up(last problem)`` when no attempt was accepted. With a ``deadline``
    (``time.monotonic()``), no attempt starts after it, and ``late(why)`` is raised (why: the
    last problem, or the backend's :class:`LLMDeadlineError`) once it has passed."""
    problem = ""
    cached = 0  # answers served by an LLM cache (CachedChat.last_from_cache)
    for attempt in range(1, max_attempts + 1):
        if deadline is not None and time.monotonic() >= deadline:
            raise _late(late, problem)
        try:
            reply = chat.complete(request(messages))
        except LLMDeadlineError as err:  # keep the last answer's problem: it is the news
            raise _late(late, f"{err}; last problem: {problem}" if problem else str(err)) from None
        except LLMTruncatedError as cut:
            # Never parsed: a cut-off JSON could still parse (a list closed early).
            reply, problem = cut.partial, truncation_problem(cut)
            messages = [*messages, {"role": "assistant", "content": reply}, *reask(problem)]
            continue
        cached += bool(getattr(chat, "last_from_cache", False))
        try:
            return accept(reply), attempt
        except Exception as err:
            if not is_problem(err):
                raise
            problem = str(err)
        messages = [*messages, {"role": "assistant", "content": reply}, *reask(problem)]
    if cached:  # the same failure again from the cache, not from the LLM: say how to ask anew
        problem += (
            f" ({cached} of the {max_attempts} answers came from the LLM cache; --refresh asks "
            "the LLM again)"
        )
    raise give_up(problem) from None


def _late(late: Callable[[str], Exception] | None, why: str) -> Exception:
    return late(why) if late is not None else LLMDeadlineError(why or "past the deadline")
