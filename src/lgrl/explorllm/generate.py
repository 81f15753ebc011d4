"""Ask an LLM for ExploRLLM's code policies: one high-level function and several low-level ones.

Every answer is untrusted: the code must be in the reply, pass the sandbox's static check and
answer a trial call (a small synthetic scene) in the sandbox with a valid action. On failure the
LLM is re-asked with the one-line problem, ``max_attempts`` times in all. Each low-level
candidate is a separate request (its number is in the prompt, so the cache keeps them apart);
:func:`lgrl.explorllm.code_policy.best_candidate` later scores them on rollouts. Accepted code is
written with a header that records it as model output, which model and when.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import torch

from lgrl.errors import LgrlError
from lgrl.explorllm.code_policy import (
    HIGH_LEVEL_ENTRY,
    LOW_LEVEL_ENTRY,
    SHIPPED_HIGH_LEVEL,
    SHIPPED_LOW_LEVEL,
    CodePolicy,
    CodePolicyError,
    shipped_source,
)
from lgrl.explorllm.observe import Perceived
from lgrl.explorllm.prompt import ask, load_prompt
from lgrl.fileio import atomic_write_text
from lgrl.llm.client import ChatBackend
from lgrl.llm.reask import deadline_after, past_deadline, request_builder
from lgrl.sandbox import SandboxLimits
from lgrl.sandbox.allowlist import TOP_LEVEL_MODULES
from lgrl.sandbox.rules import unavailable_rule
from lgrl.text2reward.answer import NoCodeError, extract_code

KINDS = {"high": (HIGH_LEVEL_ENTRY, "(state)"), "low": (LOW_LEVEL_ENTRY, "(crop, primitive)")}


class CodeGenerationError(LgrlError):
    """The LLM gave no usable code in the allowed attempts; the message has the last problem."""


def render_rules(limits: SandboxLimits) -> str:
    rules = [
        f"Import only {', '.join(TOP_LEVEL_MODULES)} (e.g. `import numpy as np`).",
        unavailable_rule(),
        f"Helper functions are fine. One call gets {limits.cpu_seconds:g} s of CPU time at most.",
    ]
    return "\n".join(f"- {rule}" for rule in rules)


def trial_scene(crop_pixels: int = 16) -> Perceived:
    """A small scene for trial calls: three letters, three bowls, letter 1 goes to bowl 2, with
    letter material near the centre of each letter crop and a wall ring in each bowl crop."""
    crops = torch.zeros(1, 6, 4, crop_pixels, crop_pixels)
    c = crop_pixels // 2
    crops[0, :3, 3, c - 3 : c + 1, c - 1 : c + 3] = 0.01
    crops[0, 3:, 3, 1, :] = crops[0, 3:, 3, -2, :] = 0.035
    command = torch.full((1, 6), -1, dtype=torch.long)
    command[0, 1] = 5
    xy = [[-0.1, 0.0], [0.0, 0.0], [0.1, 0.0], [-0.1, 0.15], [0.0, 0.15], [0.1, 0.15]]
    return Perceived(
        flat=torch.zeros(1, 1),
        detected=torch.tensor([xy]),
        crops=crops,
        holding=torch.tensor([False]),
        held=torch.tensor([-1]),
        command=command,
    )


@dataclass
class CodeGenerator:
    """Asks one chat backend for code-policy functions, with bounded re-asks."""

    chat: ChatBackend
    model: str
    temperature: float = 0.7
    max_tokens: int | None = 2048
    max_attempts: int = 3
    limits: SandboxLimits | None = None
    crop_width_m: float = 0.1
    #: Seconds one :meth:`generate_files` may take in all (every function, call, re-ask, retry
    #: and trial run); None: each call is bounded by the client's timeout and retries only.
    deadline_s: float | None = None

    def __post_init__(self) -> None:
        deadline_after(self.deadline_s)  # refuses one <= 0 before any call

    def generate(
        self, kind: str, instruction: str, candidate: int = 1, deadline: float | None = None
    ) -> str:
        """The file text of one accepted ``kind`` ('high' or 'low') function; ``deadline``
        (``time.monotonic()``) bounds it, by default ``deadline_s`` from now."""
        if deadline is None:
            deadline = deadline_after(self.deadline_s)
        entry, signature = KINDS[kind]
        limits = self.limits or SandboxLimits()
        template = load_prompt(f"{kind}_level")
        values = {"rules": render_rules(limits)}
        if kind == "high":
            values["instruction"] = instruction
        else:
            values |= {"candidate": str(candidate), "crop_width": f"{self.crop_width_m:g} m"}
        messages = template.render(**values)

        request = request_builder(
            self.model, self.temperature, self.max_tokens, template.version, deadline
        )

        def accept(reply: str) -> str:
            source = extract_code(reply, entry, signature)
            self._trial(kind, source)
            return source

        source, attempt = ask(
            self.chat,
            request,
            messages,
            accept,
            self.max_attempts,
            (NoCodeError, CodePolicyError),
            lambda problem: CodeGenerationError(
                f"the LLM gave no usable {kind}-level code in {self.max_attempts} attempt(s); "
                f"last problem: {problem}"
            ),
            deadline,
            past_deadline(CodeGenerationError, "writing the code policy", self.deadline_s),
        )
        date = datetime.now(UTC).date().isoformat()
        header = (
            f"# provenance: MODEL OUTPUT, written by {self.model} on {date} (prompt "
            f"{template.version}, {kind}-level candidate {candidate}, attempt {attempt}).\n"
            "# It passed lgrl's sandbox checks; it runs only inside the sandbox.\n"
            "# mypy: ignore-errors\n\n"
        )
        return header + source

    def _trial(self, kind: str, source: str) -> None:
        high = source if kind == "high" else shipped_source(SHIPPED_HIGH_LEVEL)
        low = source if kind == "low" else shipped_source(SHIPPED_LOW_LEVEL[0])
        with CodePolicy(high, low, 3, 0.06, limits=self.limits, label=f"{kind}-level code") as p:
            step = p.act(trial_scene())
            if bool(step.errors.any()):
                raise CodePolicyError(p.failures[-1])

    def generate_files(
        self, instruction: str, candidates: int, out_dir: Path, started: float | None = None
    ) -> tuple[Path, list[Path]]:
        """Write ``high_level.py`` and ``low_level_K.py`` (K = 1..candidates) into ``out_dir``,
        once every one of them was accepted: a failed generation leaves no folder of some files
        (the answers it paid for are in the LLM cache, so asking again costs nothing). The
        deadline's clock started at ``started`` (``time.monotonic()``), if before now."""
        deadline = deadline_after(self.deadline_s, started)
        texts = {"high_level.py": self.generate("high", instruction, deadline=deadline)}
        for k in range(1, candidates + 1):
            texts[f"low_level_{k}.py"] = self.generate("low", instruction, k, deadline)
        out_dir.mkdir(parents=True, exist_ok=True)
        high, *lows = (atomic_write_text(out_dir / name, text) for name, text in texts.items())
        return high, lows
