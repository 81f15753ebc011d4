"""The zero-shot prompt: template files in ``text2reward/prompts/``, rules from the sandbox itself.

Templates use the planners' format and parser (:func:`lgrl.planning.templates.parse_template`), so a
template's version (name plus a hash of its text) keys the LLM cache the same way. The rules list
is rendered from the sandbox's allow-list and limits rather than written out, so what the prompt
allows is what the sandbox accepts.
"""

from __future__ import annotations

from functools import cache
from importlib.resources import files

from lgrl.planning.templates import PromptTemplate, parse_template
from lgrl.sandbox import SandboxLimits
from lgrl.sandbox.allowlist import TOP_LEVEL_MODULES
from lgrl.sandbox.rules import unavailable_rule
from lgrl.text2reward.description import ENTRY, PARAMETERS, describe
from lgrl.text2reward.fields import EnvAbstraction

ZERO_SHOT = "zero_shot"
REASK = "reask"


@cache
def load_prompt(name: str) -> PromptTemplate:
    """The template ``text2reward/prompts/<name>.md`` shipped with the package."""
    text = (files("lgrl.text2reward") / "prompts" / f"{name}.md").read_text(encoding="utf-8")
    return parse_template(f"text2reward/{name}", text)


def render_rules(
    abstraction: EnvAbstraction, allow_torch: bool = True, limits: SandboxLimits | None = None
) -> str:
    """The prompt's rules as Markdown bullets."""
    limits = limits or SandboxLimits()
    env, action = PARAMETERS
    robot = abstraction.adapter.robot
    modules = [m for m in TOP_LEVEL_MODULES if allow_torch or m != "torch"]
    imports = f"Import only {', '.join(modules)} (e.g. `import numpy as np`)."
    if allow_torch:
        imports += " The inputs are numpy arrays; convert them yourself if you use torch."
    rules = [
        f"`{env}.<group>.<attribute>` (e.g. `{env}.robot.tcp_position`) is a numpy float32 array "
        f"of the shape its comment gives; `{action}` is a numpy float32 array "
        f"(N, {robot.action_dim}). Read nothing else.",
        imports,
        "Vectorise over the N copies: operate on whole arrays, no Python loop over copies.",
        "Return a float array of shape (N,) with finite values: guard divisions, square roots "
        "and logarithms.",
        unavailable_rule(),
        f"Helper functions are fine. One call of `{ENTRY}` gets {limits.cpu_seconds:g} s of CPU "
        "time at most.",
    ]
    return "\n".join(f"- {rule}" for rule in rules)


def zero_shot_messages(
    abstraction: EnvAbstraction,
    instruction: str | None = None,
    allow_torch: bool = True,
    limits: SandboxLimits | None = None,
) -> list[dict[str, str]]:
    """The first request's chat messages for the task of ``abstraction``."""
    return load_prompt(ZERO_SHOT).render(
        instruction=instruction or abstraction.adapter.instruction,
        environment=describe(abstraction).strip(),
        rules=render_rules(abstraction, allow_torch, limits),
    )


def reask_messages(problem: str) -> list[dict[str, str]]:
    """The follow-up message that hands a one-line problem back to the LLM."""
    return load_prompt(REASK).render(problem=problem)
