"""ExploRLLM's prompt files (``lgrl/explorllm/prompts/*.md``), in the planners' template format."""

from __future__ import annotations

from functools import cache
from importlib.resources import files

from lgrl.planning.templates import PromptTemplate, parse_template


@cache
def load_prompt(name: str) -> PromptTemplate:
    """The template ``prompts/<name>.md``; its version (name + text hash) keys the LLM cache."""
    text = (files("lgrl.explorllm") / "prompts" / f"{name}.md").read_text(encoding="utf-8")
    return parse_template(f"explorllm/{name}", text)
