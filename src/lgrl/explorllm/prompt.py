"""ExploRLLM's prompt files (``lgrl/explorllm/prompts/*.md``), in the planners' template format."""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from importlib.resources import files
from typing import TypeVar

from lgrl.llm.client import ChatBackend, ChatRequest
from lgrl.llm.reask import Messages, ask_until_accepted
from lgrl.planning.templates import PromptTemplate, parse_template

T = TypeVar("T")


@cache
def load_prompt(name: str) -> PromptTemplate:
    """The template ``prompts/<name>.md``; its version (name + text hash) keys the LLM cache."""
    text = (files("lgrl.explorllm") / "prompts" / f"{name}.md").read_text(encoding="utf-8")
    return parse_template(f"explorllm/{name}", text)


def ask(
    chat: ChatBackend,
    request: Callable[[Messages], ChatRequest],
    messages: Messages,
    accept: Callable[[str], T],
    max_attempts: int,
    problems: tuple[type[Exception], ...],
    give_up: Callable[[str], Exception],
    deadline: float | None = None,
    late: Callable[[str], Exception] | None = None,
) -> tuple[T, int]:
    """An ExploRLLM question: re-asked with ``prompts/reask.md`` while ``accept`` raises one of
    ``problems`` (see :func:`lgrl.llm.reask.ask_until_accepted`, also for ``deadline``)."""
    return ask_until_accepted(
        chat, request, messages, accept,
        lambda problem: load_prompt("reask").render(problem=problem), max_attempts,
        lambda err: isinstance(err, problems), give_up, deadline, late,
    )  # fmt: skip
