"""The interpreted command: which letter goes into which bowl, read from the instruction.

The paper has an LLM turn the instruction into "what to pick, where to place it". Both ways here
return moves (letter slot, bowl slot), checked against the scene's detected labels (letter names,
bowl colours, letter colours), never trusted as given:

- :class:`TemplateInterpreter` (offline default) parses the two instruction forms the tabletop
  tasks use with regular expressions; any other sentence is refused with a message.
- :class:`LLMInterpreter` asks an OpenAI-compatible model for JSON ``{"moves": [{"letter": "O",
  "bowl": "red"}, ...]}`` (prompt file ``prompts/interpret.md``), validates every name against the
  scene and re-asks with the problem, a bounded number of times.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Protocol

from lgrl.errors import LgrlError
from lgrl.explorllm.prompt import ask, load_prompt
from lgrl.llm.client import ChatBackend
from lgrl.llm.jsonparse import extract_json
from lgrl.llm.reask import request_builder

_PLACE = re.compile(
    r"^\s*pick the (?P<letter>\w+) and place it in the (?P<color>\w+) bowl\W*$", re.I
)
_ALL = re.compile(r"^\s*put all letters in the bowl of the corresponding colou?r\W*$", re.I)

Move = tuple[int, int]


class InterpretError(LgrlError, ValueError):
    """An instruction (or an LLM's reading of it) that does not fit the scene."""


@dataclass(frozen=True)
class SceneLabels:
    """What the detector names: per letter slot its letter and colour, per bowl slot its colour."""

    letters: tuple[str, ...]
    letter_colors: tuple[str, ...]
    bowl_colors: tuple[str, ...]

    def letter_slot(self, name: str) -> int:
        return _slot(self.letters, name, "letter")

    def bowl_slot(self, color: str) -> int:
        return _slot(self.bowl_colors, color, "bowl colour")


def _slot(names: tuple[str, ...], name: str, what: str) -> int:
    matches = [i for i, n in enumerate(names) if n.lower() == str(name).strip().lower()]
    if len(matches) != 1:
        found = "none" if not matches else f"{len(matches)}"
        raise InterpretError(f"{what} {name!r} matches {found} of the scene's {list(names)}")
    return matches[0]


class Interpreter(Protocol):
    def moves(self, instruction: str, labels: SceneLabels) -> list[Move]: ...


class TemplateInterpreter:
    """The two instruction forms of the tabletop tasks, parsed with regular expressions."""

    def moves(self, instruction: str, labels: SceneLabels) -> list[Move]:
        if m := _PLACE.match(instruction):
            return [(labels.letter_slot(m["letter"]), labels.bowl_slot(m["color"]))]
        if _ALL.match(instruction):
            return [(i, labels.bowl_slot(c)) for i, c in enumerate(labels.letter_colors)]
        raise InterpretError(
            f"cannot read {instruction!r} without an LLM (the offline reading knows 'Pick the "
            "[letter] and place it in the [color] bowl' and 'Put all letters in the bowl of the "
            "corresponding color')"
        )


@dataclass
class LLMInterpreter:
    """An LLM reads the instruction; its JSON answer is validated against the scene's labels."""

    chat: ChatBackend
    model: str
    max_attempts: int = 3

    def moves(self, instruction: str, labels: SceneLabels) -> list[Move]:
        template = load_prompt("interpret")
        scene = "\n".join(
            [
                f"- letter {n} ({c})"
                for n, c in zip(labels.letters, labels.letter_colors, strict=True)
            ]
            + [f"- {c} bowl" for c in labels.bowl_colors]
        )
        messages = template.render(instruction=instruction, scene=scene)

        request = request_builder(self.model, 0.0, None, template.version)

        def accept(reply: str) -> list[Move]:
            data = extract_json(reply)
            if not isinstance(data, dict) or not isinstance(data.get("moves"), list):
                raise InterpretError('expected a JSON object {"moves": [...]}')
            moves = []
            for move in data["moves"]:
                if not isinstance(move, dict) or {"letter", "bowl"} - move.keys():
                    raise InterpretError(f"each move needs 'letter' and 'bowl', got {move!r}")
                moves.append((labels.letter_slot(move["letter"]), labels.bowl_slot(move["bowl"])))
            if not moves or len({m[0] for m in moves}) != len(moves):
                raise InterpretError("give each letter to move exactly once, at least one")
            return moves

        moves, _ = ask(
            self.chat,
            request,
            messages,
            accept,
            self.max_attempts,
            (InterpretError, ValueError),
            lambda problem: InterpretError(
                f"the LLM gave no usable reading of {instruction!r} in {self.max_attempts} "
                f"attempt(s); last problem: {problem}"
            ),
        )
        return moves
