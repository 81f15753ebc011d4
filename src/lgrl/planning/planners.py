"""The three LLM planners of LGRL (Algorithm 1): task planner T, modality identifier M, affordance
planner Ψ (one prompt for pick poses, one for transport goals).

``T(instruction, scene)`` gives n primitives; ``M`` gives m_j alternatives in words for each; ``Ψ``
gives a symbolic pose spec for each alternative — 1 + n + Σm calls when every answer is valid.
Every answer is untrusted text: it is parsed as JSON data, validated against its schema and the
scene, and on failure re-asked with the problem appended (``max_attempts`` in all), then a
:class:`PlanningError` names the planner and what was wrong.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from lgrl.envs.scene import SceneDescription
from lgrl.errors import LgrlError
from lgrl.llm.client import ChatBackend, ChatRequest
from lgrl.llm.jsonparse import NoJSONError, extract_json
from lgrl.llm.reask import ask_until_accepted, deadline_after, past_deadline
from lgrl.llm.structured import ResponseSchema
from lgrl.planning.json_schema import REASONING_KEY, list_of, model_schema, with_reasoning
from lgrl.planning.plan import Plan, TaskPlanAnswer, task_plan_problems
from lgrl.planning.schemas import (
    MAX_PRIMITIVES,
    ModalityAnswer,
    PlanStep,
    PrimitiveCall,
    Provenance,
    describe_validation_error,
)
from lgrl.planning.templates import PromptTemplate, load_prompt
from lgrl.planning.text import render_calls, render_primitives, render_scene
from lgrl.primitives.registry import primitive_of, primitives

T = TypeVar("T")

#: Prompt files of the planners that are not a primitive's own, in Algorithm 1's order.
PROMPTS = {"task": "task_planner", "modality": "modality_identifier"}
_TITLES = {"task": "task planner", "modality": "affordance modality identifier"}
_REASK = "reask"


@dataclass(frozen=True)
class _WaitReporting:
    """The planner's chat for one query: each call is counted, and while one is in flight it is
    reported to the planner's ``on_wait(title, seconds waited)`` every ``wait_report_s``."""

    planner: LLMPlanner
    title: str

    @property
    def last_from_cache(self) -> bool:
        return bool(getattr(self.planner.chat, "last_from_cache", False))

    def complete(self, request: ChatRequest) -> str:
        planner = self.planner
        planner.calls += 1
        if planner.on_wait is None:
            return planner.chat.complete(request)
        done = threading.Event()
        started = time.monotonic()
        report = planner.on_wait

        def watch() -> None:
            while not done.wait(planner.wait_report_s):
                report(self.title, time.monotonic() - started)

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        try:
            return planner.chat.complete(request)
        finally:
            done.set()
            watcher.join()


class PlanningError(LgrlError, RuntimeError):
    """A planner gave no valid answer within its attempts."""


class AnswerProblem(ValueError):
    """An answer that parsed but does not fit the scene; the message is sent back to the LLM."""


@dataclass
class LLMPlanner:
    """Runs Algorithm 1 against one chat backend (a server, a cache in front of one, or a fake)."""

    chat: ChatBackend
    model: str
    temperature: float = 0.0
    max_tokens: int | None = 1024
    max_attempts: int = 3
    #: Send each answer's JSON schema, with the scene's names as enums, as structured output
    #: (:mod:`lgrl.planning.json_schema`); off: the prompts alone ask for the format.
    structured: bool = True
    #: Seconds the whole planning of a task may take (every call, re-ask, retry and wait);
    #: None: each call is bounded by the client's timeout and retries only.
    deadline_s: float | None = None
    #: Called every ``wait_report_s`` while a call is in flight, with the planner's title and the
    #: seconds it has waited (e.g. to print a progress line); None: silent.
    on_wait: Callable[[str, float], None] | None = None
    wait_report_s: float = 5.0

    def __post_init__(self) -> None:
        deadline_after(self.deadline_s)  # refuses one <= 0 here; each plan() starts the clock
        self._deadline: float | None = None
        #: Planner queries begun and LLM calls made by the last :meth:`plan` (the calls beyond
        #: one per query were re-asks), whether it gave a plan or not.
        self.queries = 0
        self.calls = 0

    @property
    def reasks(self) -> int:
        return self.calls - self.queries

    def plan(
        self,
        scene: SceneDescription,
        instruction: str | None = None,
        started: float | None = None,
    ) -> Plan:
        """The full plan: primitives, their alternatives and a pose spec for each.

        ``started`` (``time.monotonic()``) is when the deadline's clock started, if before this
        call (a command's start-up counts towards the time its user gave it)."""
        instruction = instruction or scene.instruction
        self.queries = self.calls = 0
        self._deadline = deadline_after(self.deadline_s, started)
        context = _Context(render_scene(scene), instruction)
        calls = self.task_plan(scene, context)
        context.plan = render_calls(calls)
        steps: list[PlanStep] = []
        for index, call in enumerate(calls):
            descriptions = self.modalities(context, call, index, len(calls))
            alternatives = [
                {"description": d, "spec": self.affordance(scene, context, call, d)}
                for d in descriptions
            ]
            # The step model types its alternatives (e.g. PickAlternative): let it validate them.
            step_type = primitive_of(call).step_model
            steps.append(
                step_type.model_validate({**call.model_dump(), "alternatives": alternatives})
            )
        return Plan(
            task=scene.task_id,
            instruction=instruction,
            provenance=self.provenance(),
            primitives=steps,
        )

    def provenance(self) -> Provenance:
        # Provenance allows extra keys; these two are recorded for LLM plans only.
        extra: dict[str, Any] = {
            "temperature": self.temperature,
            "prompts": {
                **{name: load_prompt(file).version for name, file in PROMPTS.items()},
                **{name: p.affordance_prompt().version for name, p in primitives().items()},
            },
        }
        return Provenance(
            source="llm", model=self.model, date=datetime.now(UTC).date().isoformat(), **extra
        )

    def task_plan(self, scene: SceneDescription, context: _Context) -> list[PrimitiveCall]:
        """T: the ordered primitive calls."""

        def check(data: Any) -> list[PrimitiveCall]:
            calls = TaskPlanAnswer.model_validate(data).primitives
            _raise_problems(task_plan_problems(scene, calls))
            return calls

        calls = [p.call_schema(scene) for p in primitives().values()]
        return self._ask(
            load_prompt(PROMPTS["task"]),
            _TITLES["task"],
            check,
            list_of("primitives", calls, 1, MAX_PRIMITIVES),
            scene=context.scene,
            instruction=context.instruction,
            primitives=render_primitives(),
        )

    def modalities(
        self, context: _Context, call: PrimitiveCall, index: int, count: int
    ) -> list[str]:
        """M: the alternatives of one primitive, in words."""
        return self._ask(
            load_prompt(PROMPTS["modality"]),
            f"{_TITLES['modality']} for {call.signature()}",
            lambda data: ModalityAnswer.model_validate(data).alternatives,
            model_schema(ModalityAnswer),
            **context.values(),
            primitive=f"step {index + 1} of {count}: {call.signature()}",
        )

    def affordance(
        self, scene: SceneDescription, context: _Context, call: PrimitiveCall, alternative: str
    ) -> BaseModel:
        """Ψ: the symbolic pose spec of one alternative, by the primitive's own planner."""
        primitive = primitive_of(call)

        def check(data: Any) -> BaseModel:
            spec = primitive.spec_model.model_validate(data)
            _raise_problems(primitive.spec_problems(scene, call, spec))
            return spec

        return self._ask(
            primitive.affordance_prompt(),
            f"{primitive.affordance_title} for {call.signature()} {alternative!r}",
            check,
            primitive.spec_schema(scene, call),
            **context.values(),
            primitive=call.signature(),
            alternative=alternative,
        )

    def _ask(
        self,
        template: PromptTemplate,
        title: str,
        check: Callable[[Any], T],
        schema: dict[str, Any],
        **values: str,
    ) -> T:
        """One planner query with bounded re-asks; ``check`` turns parsed JSON into the answer,
        whose JSON schema is ``schema`` (sent when :attr:`structured`).

        ``title`` (e.g. ``pick affordance planner for pick(Peg) 'from above'``) names the planner
        in the error message.
        """
        response_schema = (
            ResponseSchema.of(template.name, with_reasoning(schema)) if self.structured else None
        )

        def accept(reply: str) -> T:
            try:
                return check(_without_reasoning(extract_json(reply)))
            except ValidationError as err:
                raise AnswerProblem(
                    f"the JSON does not match the required format ({describe_validation_error(err)})"
                ) from None

        self.queries += 1
        answer, _ = ask_until_accepted(
            _WaitReporting(self, title),
            lambda messages: self._request(template, messages, response_schema),
            template.render(**values),
            accept,
            lambda problem: load_prompt(_REASK).render(problem=problem),
            self.max_attempts,
            is_problem=lambda err: isinstance(err, NoJSONError | AnswerProblem),
            give_up=lambda problem: PlanningError(
                f"the {title} gave no valid answer in {self.max_attempts} attempt(s); "
                f"last problem: {problem}"
            ),
            deadline=self._deadline,
            late=past_deadline(PlanningError, "planning", self.deadline_s, at=f"the {title}"),
        )
        return answer

    def _request(
        self,
        template: PromptTemplate,
        messages: Sequence[dict[str, str]],
        response_schema: ResponseSchema | None,
    ) -> ChatRequest:
        return ChatRequest.build(
            self.model,
            messages,
            temperature=self.temperature,
            max_tokens=self.max_tokens,
            prompt_version=template.version,
            response_schema=response_schema,
            deadline=self._deadline,
        )


@dataclass
class _Context:
    """Text every downstream prompt repeats: the scene, the instruction and the task plan."""

    scene: str
    instruction: str
    plan: str = ""

    def values(self) -> dict[str, str]:
        return {"scene": self.scene, "instruction": self.instruction, "plan": self.plan}


def _without_reasoning(data: Any) -> Any:
    if isinstance(data, dict):
        return {k: v for k, v in data.items() if k != REASONING_KEY}
    return data


def _raise_problems(problems: list[str]) -> None:
    if problems:
        raise AnswerProblem("; ".join(problems))
