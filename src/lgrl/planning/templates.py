"""Prompt templates stored as Markdown files in ``planning/prompts/``.

A file holds a system part and a user part, each introduced by a marker line
``<!-- role: system -->`` / ``<!-- role: user -->``. Placeholders are ``{{name}}`` (not
``str.format`` braces, so JSON examples need no escaping); rendering fails on a missing or unknown
one. A template's version is its name plus a hash of its text, so editing a prompt invalidates the
cached answers it produced.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from functools import cache
from importlib.resources import files

_MARKER = re.compile(r"^<!--\s*role:\s*(system|user)\s*-->\s*$", re.MULTILINE)
_PLACEHOLDER = re.compile(r"\{\{\s*([a-z_]+)\s*\}\}")


@dataclass(frozen=True)
class PromptTemplate:
    name: str
    system: str
    user: str
    version: str

    def placeholders(self) -> set[str]:
        return set(_PLACEHOLDER.findall(self.system + self.user))

    def render(self, **values: str) -> list[dict[str, str]]:
        """Chat messages with every placeholder filled in."""
        needed = self.placeholders()
        if missing := needed - values.keys():
            raise KeyError(f"prompt {self.name!r} needs {sorted(missing)}")
        if unknown := values.keys() - needed:
            raise KeyError(f"prompt {self.name!r} has no placeholders {sorted(unknown)}")

        def fill(text: str) -> str:
            return _PLACEHOLDER.sub(lambda m: values[m.group(1)], text).strip()

        messages = [{"role": "system", "content": fill(self.system)}] if self.system.strip() else []
        return messages + [{"role": "user", "content": fill(self.user)}]


def parse_template(name: str, text: str) -> PromptTemplate:
    parts: dict[str, str] = {}
    matches = list(_MARKER.finditer(text))
    for i, match in enumerate(matches):
        end = matches[i + 1].start() if i + 1 < len(matches) else len(text)
        parts[match.group(1)] = text[match.end() : end]
    if "user" not in parts:
        raise ValueError(f"prompt {name!r} has no '<!-- role: user -->' section")
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]
    return PromptTemplate(name, parts.get("system", ""), parts["user"], f"{name}@{digest}")


@cache
def load_prompt(name: str) -> PromptTemplate:
    """The template ``planning/prompts/<name>.md`` shipped with the package."""
    text = (files("lgrl.planning") / "prompts" / f"{name}.md").read_text(encoding="utf-8")
    return parse_template(name, text)
