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
    model: str,
    temperature: float,
    max_tokens: int | None,
    prompt_version: str,
    deadline: float | None = None,
) -> Callable[[Messages], ChatRequest]:
    """The requests of one conversation: same model, sampling and deadline, growing history."""

    def build(history: Messages) -> ChatRequest:
        return ChatRequest.build(
            model, history, temperature=temperature, max_tokens=max_tokens,
            prompt_version=prompt_version, deadline=deadline,
        )  # fmt: skip

    return build


def deadline_after(seconds: float | None, started: float | None = None) -> float | None:
    """The ``time.monotonic()`` deadline ``seconds`` after ``started`` (default: now); None for
    no deadline. Every LLM conversation with a user's ``--deadline`` starts its clock here."""
    if seconds is None:
        return None
    if not seconds > 0:
        raise ValueError(f"a deadline must be > 0 s, got {seconds:g}")
    return (time.monotonic() if started is None else started) + seconds


def truncation_problem(cut: LLMTruncatedError) -> tuple[str, str]:
    """When an answer was cut off at the token limit: what the user reads if it stays the last
    problem, and what the model is told (the same fact, with how to answer again)."""
    limit = f" of {cut.max_tokens} tokens" if cut.max_tokens else ""
    fact = f"the answer was cut off at the length limit{limit} before it ended"
    return fact, f"your {fact[4:]}; answer again, shorter: the answer alone, with no text around it"


def past_deadline(
    error: Callable[[str], Exception], what: str, seconds: float | None, at: str = ""
) -> Callable[[str], Exception]:
    """The ``late`` of :func:`ask_until_accepted`: ``error`` saying that ``what`` ran past its
    deadline of ``seconds`` (``at`` where), with why (the last problem) when there is one."""

    def late(why: str) -> Exception:
        where = f" at {at}" if at else ""
        because = f" ({why})" if why else ""
        return error(f"{what} ran past its deadline of {seconds:g} s{where}{because}")

    return late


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
            problem, told = truncation_problem(cut)
            messages = [*messages, {"role": "assistant", "content": cut.partial}, *reask(told)]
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
