"""Text2Reward, zero-shot: an LLM writes the dense reward from the environment abstraction.

Every answer is untrusted code. It must hold a code block defining ``compute_dense_reward(env,
action)``, pass the sandbox's static check, and run once in the sandbox on a synthetic state with a
finite (N,) result. On failure the LLM is re-asked with the one-line problem (``max_attempts`` in
all), then a :class:`RewardGenerationError` names what was wrong. Calls go through any
:class:`~lgrl.llm.ChatBackend`, normally a :class:`~lgrl.llm.CachedChat`, so answers are cached
like the planners' and a re-run costs nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime

from lgrl.llm.client import ChatBackend
from lgrl.llm.reask import ask_until_accepted, deadline_after, past_deadline, request_builder
from lgrl.sandbox import SandboxError, SandboxLimits
from lgrl.text2reward.answer import NoCodeError, extract_code
from lgrl.text2reward.errors import RewardGenerationError
from lgrl.text2reward.fields import EnvAbstraction
from lgrl.text2reward.function import check_reward_source
from lgrl.text2reward.prompt import ZERO_SHOT, load_prompt, reask_messages, zero_shot_messages
from lgrl.text2reward.trial import trial_run

#: Sandbox failures that are the caller's, not the code's: re-asking cannot fix them.
_NOT_THE_CODES = frozenset({"input", "closed"})


@dataclass(frozen=True)
class GeneratedReward:
    """An accepted reward function and how it was made."""

    task: str
    source: str
    model: str
    prompt_version: str
    attempts: int
    date: str

    def file_text(self) -> str:
        """The reward file: a provenance header, then the code as the model wrote it."""
        header = [
            f"# Text2Reward zero-shot reward for {self.task}: MODEL OUTPUT, written by {self.model}",
            f"# on {self.date} (prompt {self.prompt_version}, accepted at attempt {self.attempts}).",
            "# It passed lgrl's sandbox checks; it runs only inside the sandbox.",
            "# mypy: ignore-errors",
        ]
        return "\n".join(header) + "\n\n" + self.source


@dataclass
class RewardGenerator:
    """Asks one chat backend for a task's reward function, with bounded re-asks."""

    chat: ChatBackend
    model: str
    temperature: float = 0.0
    max_tokens: int | None = 2048
    max_attempts: int = 3
    allow_torch: bool = True
    limits: SandboxLimits | None = None
    #: Seconds one :meth:`generate` may take in all (every call, re-ask, retry and trial run);
    #: None: each call is bounded by the client's timeout and retries only.
    deadline_s: float | None = None

    def __post_init__(self) -> None:
        deadline_after(self.deadline_s)  # refuses one <= 0 before any call

    def generate(
        self,
        abstraction: EnvAbstraction,
        instruction: str | None = None,
        started: float | None = None,
    ) -> GeneratedReward:
        """A reward function for the task of ``abstraction`` that ran once in the sandbox.
        ``started`` (``time.monotonic()``): when the deadline's clock started, if before now."""
        version = load_prompt(ZERO_SHOT).version
        messages = zero_shot_messages(abstraction, instruction, self.allow_torch, self.limits)
        deadline = deadline_after(self.deadline_s, started)
        request = request_builder(self.model, self.temperature, self.max_tokens, version, deadline)

        def is_problem(err: Exception) -> bool:
            if isinstance(err, SandboxError):
                return err.reason not in _NOT_THE_CODES
            return isinstance(err, NoCodeError)

        source, attempt = ask_until_accepted(
            self.chat,
            request,
            messages,
            lambda reply: self._accept(reply, abstraction),
            reask_messages,
            self.max_attempts,
            is_problem,
            lambda problem: RewardGenerationError(
                f"the Text2Reward generator for {abstraction.task_id} gave no usable reward in "
                f"{self.max_attempts} attempt(s); last problem: {problem}"
            ),
            deadline,
            past_deadline(RewardGenerationError, "the reward's generation", self.deadline_s),
        )
        date = datetime.now(UTC).date().isoformat()
        return GeneratedReward(abstraction.task_id, source, self.model, version, attempt, date)

    def _accept(self, reply: str, abstraction: EnvAbstraction) -> str:
        source = extract_code(reply)
        checked = check_reward_source(source)
        if checked.uses_torch and not self.allow_torch:
            raise SandboxError(
                "reward code imports torch, which this prompt does not allow (use numpy)",
                reason="refused",
            )
        trial_run(source, abstraction, self.limits)
        return source
