"""A plan and the task planner's answer as validated data, and their checks against a scene.

Above the primitive registry: each call and step is validated by the schema of the primitive it
names (a discriminated union over the registered primitives), and each primitive judges its own
calls and specs, so this module asks the registry; the bare schemas below it
(:mod:`lgrl.planning.schemas`) and the scene queries (:mod:`lgrl.planning.scene_check`) know no
primitive. A plan is ``{"format", "task", "instruction", "provenance", "primitives": [...]}`` with
primitives in execution order, each a call of a registered primitive with its alternatives.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

from pydantic import Field, SerializeAsAny, field_validator

from lgrl.envs.scene import SceneDescription
from lgrl.planning.scene_check import object_problem
from lgrl.planning.schemas import (
    MAX_PRIMITIVES,
    PLAN_FORMAT,
    Description,
    Name,
    PlanStep,
    PrimitiveCall,
    Provenance,
    Strict,
)
from lgrl.primitives.registry import primitive_of, validate_calls, validate_steps


class TaskPlanAnswer(Strict):
    """Answer of the task planner T: calls of registered primitives, each checked by its schema."""

    primitives: list[SerializeAsAny[PrimitiveCall]] = Field(min_length=1, max_length=MAX_PRIMITIVES)

    @field_validator("primitives", mode="before")
    @classmethod
    def _by_primitive(cls, value: Any) -> Any:
        return validate_calls(value)


class Plan(Strict):
    """A stored plan: its task and instruction, who made it, and the planned steps in order."""

    format: Literal[1] = PLAN_FORMAT
    task: Name
    instruction: Description
    provenance: Provenance
    primitives: list[SerializeAsAny[PlanStep]] = Field(min_length=1, max_length=MAX_PRIMITIVES)

    @field_validator("primitives", mode="before")
    @classmethod
    def _by_primitive(cls, value: Any) -> Any:
        return validate_steps(value)

    def to_json_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json", exclude_none=True)


def task_plan_problems(scene: SceneDescription, calls: Sequence[PrimitiveCall]) -> list[str]:
    """Every named object exists, and each call fits what is held before it (its primitive says)."""
    problems: list[str] = []
    held: str | None = None
    for i, call in enumerate(calls):
        where = f"step {i + 1} {call.signature()}"
        for name in call.named_objects().values():
            problems += object_problem(scene, name, where)
        found, held = primitive_of(call).call_problems(scene, call, held, where)
        problems += found
    return problems


def plan_problems(scene: SceneDescription, plan: Plan) -> list[str]:
    """Everything above, for a whole stored plan, and every alternative's spec."""
    problems = []
    if plan.task != scene.task_id:
        problems.append(f"the plan is for task {plan.task!r}, the scene is {scene.task_id!r}")
    problems += task_plan_problems(scene, plan.primitives)
    for step in plan.primitives:
        primitive = primitive_of(step)
        for alt in step.alternatives:
            problems += primitive.spec_problems(scene, step, alt.spec)
    return problems
