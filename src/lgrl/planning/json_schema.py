"""JSON schemas of planner answers, narrowed to one scene: its names as enums.

A pydantic model gives an answer's shape; a scene gives the names an answer may use. Sent as
structured output (:mod:`lgrl.llm.structured`), the narrowed schema lets a constrained decoder
produce only names that exist, which a prompt alone cannot. The checks against the scene still
run on every answer (a schema says nothing of geometry, and not every server applies it).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import Any

from pydantic import BaseModel

#: Free-text key the planner prompts allow before the answer (dropped before validation).
REASONING_KEY = "reasoning"

#: Allowed values of a field: a list for a string field, or one list per position of a tuple.
Allowed = Sequence[str] | tuple[Sequence[str], ...]


def model_schema(
    model: type[BaseModel], enums: Mapping[str, Allowed] | None = None
) -> dict[str, Any]:
    """``model``'s JSON schema with each field of ``enums`` limited to its values."""
    schema = copy.deepcopy(model.model_json_schema())
    for name, values in (enums or {}).items():
        field = schema["properties"][name]
        if isinstance(values, tuple):  # a list of fixed-length tuples, e.g. axis pairs
            items = field["items"]["prefixItems"]
            for position, allowed in zip(items, values, strict=True):
                _limit(position, allowed)
        else:
            _limit(field, values)
    return schema


def _limit(field: dict[str, Any], values: Sequence[str]) -> None:
    field.pop("maxLength", None)
    field.pop("minLength", None)
    field["enum"] = list(values) if values else [""]  # nothing allowed: no name validates


def with_reasoning(schema: dict[str, Any]) -> dict[str, Any]:
    """``schema`` that also allows the prompts' free-text ``reasoning`` key (first)."""
    out = dict(schema)
    out["properties"] = {REASONING_KEY: {"type": "string"}, **schema["properties"]}
    return out


def list_of(
    name: str, items: Sequence[dict[str, Any]], min_items: int, max_items: int
) -> dict[str, Any]:
    """An object with one array field ``name`` whose items match any of ``items``; their
    ``$defs`` move to the root, where ``$ref`` s resolve."""
    defs: dict[str, Any] = {}
    bare = []
    for item in items:
        item = dict(item)
        defs.update(item.pop("$defs", {}))
        bare.append(item)
    array = {
        "type": "array",
        "items": {"anyOf": bare},
        "minItems": min_items,
        "maxItems": max_items,
    }
    schema: dict[str, Any] = {
        "type": "object",
        "properties": {name: array},
        "required": [name],
        "additionalProperties": False,
    }
    if defs:
        schema["$defs"] = defs
    return schema
