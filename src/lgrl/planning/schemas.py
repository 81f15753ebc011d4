"""Pydantic schemas of planner answers and of a stored plan (the JSON the planners produce).

Shapes only; whether the names exist in a scene is checked by :mod:`lgrl.planning.scene_check`.
A plan is ``{"format", "task", "instruction", "provenance", "primitives": [...]}`` with primitives in
execution order, each ``pick`` or ``transport`` with its alternatives (a description in words and a
symbolic pose spec).
"""

from __future__ import annotations

from enum import Enum
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StringConstraints,
    ValidationError,
    field_validator,
)

PLAN_FORMAT = 1
MAX_PRIMITIVES = 8
MAX_ALTERNATIVES = 4

Name = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=64)]
Ref = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=128)]
Description = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=300)]


class _Strict(BaseModel):
    """Unknown keys are errors: a misspelt field must be re-asked, not silently dropped."""

    model_config = ConfigDict(extra="forbid")


class TransportMode(str, Enum):
    DEFAULT = "DEFAULT"  # move the held object to the goal and keep holding it
    PLACE = "PLACE"  # release it at the goal
    INSERT = "INSERT"  # fine, slow final approach along the approach axis


class PickCall(_Strict):
    name: Literal["pick"]
    object: Name

    def signature(self) -> str:
        return f"pick({self.object})"


class TransportCall(_Strict):
    name: Literal["transport"]
    object: Name
    target: Name
    mode: TransportMode = TransportMode.DEFAULT

    def signature(self) -> str:
        return f"transport({self.object}, {self.target}, mode={self.mode.value})"


PrimitiveCall = Annotated[PickCall | TransportCall, Field(discriminator="name")]


class TaskPlanAnswer(_Strict):
    """Answer of the task planner T."""

    primitives: list[PrimitiveCall] = Field(min_length=1, max_length=MAX_PRIMITIVES)


class ModalityAnswer(_Strict):
    """Answer of the affordance modality identifier M: feasible alternatives, in words."""

    alternatives: list[Description] = Field(min_length=1, max_length=MAX_ALTERNATIVES)

    @field_validator("alternatives")
    @classmethod
    def _distinct(cls, value: list[str]) -> list[str]:
        if len({v.lower() for v in value}) != len(value):
            raise ValueError("alternatives must be distinct")
        return value


class PickSpec(_Strict):
    """Where and how to grasp: a keypoint of the object and the gripper's z/x axes (or DEFAULT)."""

    position: Ref
    z_axis: Ref = "DEFAULT"
    x_axis: Ref = "DEFAULT"


class TransportSpec(_Strict):
    """Object-centric goal: which keypoint goes where, which axes align, how to approach."""

    object_keypoint: Ref
    target_keypoint: Ref
    #: [object_axis, target_axis] pairs: 0 keeps the object's orientation, 1 aligns an axis, 2 fix it.
    aligned_axes: list[tuple[Ref, Ref]] = Field(default_factory=list, max_length=2)
    #: A world axis or an axis of the target; the final approach runs along this line.
    approach_axis: Ref
    #: Metres from the target keypoint along ``approach_axis`` (positive = the axis' direction).
    offset: float = Field(default=0.0, ge=-0.5, le=0.5)

    @field_validator("aligned_axes")
    @classmethod
    def _distinct_pairs(cls, value: list[tuple[str, str]]) -> list[tuple[str, str]]:
        if len(value) == 2 and (value[0][0] == value[1][0] or value[0][1] == value[1][1]):
            raise ValueError("the two aligned axis pairs must use different axes")
        return value


class PickAlternative(_Strict):
    description: Description
    spec: PickSpec


class TransportAlternative(_Strict):
    description: Description
    spec: TransportSpec


class PickStep(PickCall):
    alternatives: list[PickAlternative] = Field(min_length=1, max_length=MAX_ALTERNATIVES)


class TransportStep(TransportCall):
    alternatives: list[TransportAlternative] = Field(min_length=1, max_length=MAX_ALTERNATIVES)


PlannedPrimitive = Annotated[PickStep | TransportStep, Field(discriminator="name")]


class Provenance(BaseModel):
    """Who made a plan: ``reference`` (authored by people) or ``llm`` (with model and date)."""

    model_config = ConfigDict(extra="allow")

    source: Literal["reference", "llm"]
    author: str | None = None
    model: str | None = None
    date: str | None = None


class Plan(_Strict):
    format: Literal[1] = PLAN_FORMAT
    task: Name
    instruction: Description
    provenance: Provenance
    primitives: list[PlannedPrimitive] = Field(min_length=1, max_length=MAX_PRIMITIVES)

    def to_json_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json", exclude_none=True)


def describe_validation_error(err: ValidationError, limit: int = 4) -> str:
    """A pydantic error as one line, e.g. ``primitives.0.object: Field required; ...``."""
    parts = []
    for item in err.errors()[:limit]:
        loc = ".".join(str(p) for p in item["loc"]) or "(top level)"
        parts.append(f"{loc}: {item['msg']}")
    more = err.error_count() - limit
    if more > 0:
        parts.append(f"and {more} more")
    return "; ".join(parts)
