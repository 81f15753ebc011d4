"""Pydantic schemas every plan is built from: a primitive call, a planned step, an alternative,
the modality answer and a plan's provenance (the bottom of the planning layer).

Shapes only. The schema of each call and spec belongs to its primitive (:mod:`lgrl.primitives`,
which builds on these); the models that dispatch on a call's ``name`` to those schemas, ``Plan``
and ``TaskPlanAnswer``, live above the primitive registry in :mod:`lgrl.planning.plan`, and
whether the names exist in a scene is checked by :mod:`lgrl.planning.scene_check`.
"""

from __future__ import annotations

from typing import Annotated, Any, Final, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    SerializeAsAny,
    StringConstraints,
    ValidationError,
    field_validator,
)

from lgrl.plaintext import first_control_character

PLAN_FORMAT: Final = 1
MAX_PRIMITIVES = 8
MAX_ALTERNATIVES = 4

MAX_DESCRIPTION_CHARS = 300


def one_plain_line(text: str) -> str:
    """Refuse control characters (newlines, tabs, escapes): an LLM's text is echoed in plans and
    error lines, where a newline would forge a line and an ANSI escape would rewrite the terminal."""
    bad = first_control_character(text)
    if bad is not None:
        raise ValueError(f"contains the control character {bad!r}; give one line of plain text")
    return text


_Plain = AfterValidator(one_plain_line)
Name = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=64), _Plain]
Ref = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=128), _Plain]
#: A length in metres within half a metre either way; a number, not text or a bool.
Metres = Annotated[float, Field(ge=-0.5, le=0.5, strict=True)]
#: A world-frame displacement (m) along x, y and z: where a plan names a point beside a keypoint.
Shift = tuple[Metres, Metres, Metres]
Description = Annotated[
    str,
    StringConstraints(strip_whitespace=True, min_length=1, max_length=MAX_DESCRIPTION_CHARS),
    _Plain,
]


class Strict(BaseModel):
    """Unknown keys are errors: a misspelt field must be re-asked, not silently dropped. A NaN
    or infinite number is refused as such (JSON from Python writes them), not as out of range."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class PrimitiveCall(Strict):
    """A task-planner call: the primitive's name and the object it manipulates (each primitive's
    call schema adds its own fields)."""

    name: str
    object: Name

    def signature(self) -> str:
        return f"{self.name}({self.object})"

    def named_objects(self) -> dict[str, str]:
        """Field -> object name, for every object the call names (each must exist)."""
        return {"object": self.object}


class Alternative(Strict):
    """One way of carrying out a step: a description in words and its symbolic pose spec."""

    description: Description
    spec: Any


class PlanStep(PrimitiveCall):
    """A planned step: the call plus its alternatives (each primitive's step schema types them)."""

    alternatives: list[SerializeAsAny[Alternative]] = Field(
        min_length=1, max_length=MAX_ALTERNATIVES
    )


class ModalityAnswer(Strict):
    """Answer of the affordance modality identifier M: feasible alternatives, in words."""

    alternatives: list[Description] = Field(min_length=1, max_length=MAX_ALTERNATIVES)

    @field_validator("alternatives")
    @classmethod
    def _distinct(cls, value: list[str]) -> list[str]:
        if len({v.lower() for v in value}) != len(value):
            raise ValueError("alternatives must be distinct")
        return value


class Provenance(BaseModel):
    """Who made a plan: ``reference`` (authored by people) or ``llm`` (with model and date)."""

    model_config = ConfigDict(extra="allow")

    source: Literal["reference", "llm"]
    author: str | None = None
    model: str | None = None
    date: str | None = None


#: Provenance of a plan the lgrl developers wrote by hand (shipped plans say so, never "llm").
LGRL_REFERENCE_PROVENANCE: dict[str, str] = {
    "source": "reference",
    "author": "lgrl developers",
    "note": "written by hand from the task's scene description; not LLM output",
}


def _escaped(text: str) -> str:
    return text if text.isprintable() else ascii(text)


def describe_validation_error(err: ValidationError, limit: int = 4) -> str:
    """A pydantic error as one line, e.g. ``primitives.0.object: Field required; ...``."""
    parts = []
    for item in err.errors()[:limit]:
        # A location can hold the answer's own keys: escaped, so no key can forge a line.
        loc = ".".join(_escaped(str(p)) for p in item["loc"]) or "(top level)"
        parts.append(f"{loc}: {item['msg']}")
    more = err.error_count() - limit
    if more > 0:
        parts.append(f"and {more} more")
    return "; ".join(parts)
