"""Structured outputs: sending an answer's JSON schema with a request, in the form a server takes.

OpenAI-compatible servers differ in how they take a schema. OpenAI and vLLM take
``response_format={"type": "json_schema", "json_schema": {...}}``; ``llama-cpp-python``'s server
(0.3.x) refuses that with HTTP 500 ("response_format.type must be 'text' or 'json_object'") and
takes ``{"type": "json_object", "schema": {...}}`` instead; Ollama takes the schema as ``format``.
A client therefore tries the forms in :data:`FORMS` order, moves on when a server refuses one
(recognised by its error message naming the format, whatever the status code), and keeps the
form that worked for the rest of the run. The last form sends no schema at all: the prompt alone
asks for JSON. A schema constrains the answer's shape and names only; the scene checks still
judge the geometry, and a wrong answer is still re-asked.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Any

#: The forms, in the order a client tries them: OpenAI's structured outputs, the llama.cpp
#: server's JSON mode with a schema, Ollama's ``format``, plain JSON mode, the prompt alone.
FORMS = ("json_schema", "json_object_schema", "ollama_format", "json_object", "prompt")

#: An error message that names the response format: the server refuses the form, not the request.
_REFUSAL = re.compile(r"response_format|json_schema|json_object|\bschema\b|\bformat\b", re.I)


@dataclass(frozen=True)
class ResponseSchema:
    """A named JSON schema (kept as canonical JSON text, so a request stays hashable and its
    cache key stable)."""

    name: str
    schema_json: str

    @classmethod
    def of(cls, name: str, schema: dict[str, Any]) -> ResponseSchema:
        return cls(name, json.dumps(schema, sort_keys=True, separators=(",", ":")))

    @property
    def schema(self) -> dict[str, Any]:
        value: dict[str, Any] = json.loads(self.schema_json)
        return value


def request_params(form: str, schema: ResponseSchema) -> dict[str, Any]:
    """The ``chat.completions.create`` keyword arguments that send ``schema`` in ``form``."""
    if form == "json_schema":
        spec = {"name": schema.name, "schema": schema.schema, "strict": False}
        return {"response_format": {"type": "json_schema", "json_schema": spec}}
    if form == "json_object_schema":
        return {"response_format": {"type": "json_object", "schema": schema.schema}}
    if form == "ollama_format":
        return {"extra_body": {"format": schema.schema}}
    if form == "json_object":
        return {"response_format": {"type": "json_object"}}
    if form == "prompt":
        return {}
    raise ValueError(f"unknown structured-output form {form!r}; forms are {', '.join(FORMS)}")


def is_format_refusal(status: int | None, message: str) -> bool:
    """Whether a failed request was the server refusing the response format (so the next form
    may work), not a failure of the request itself: a client error or a server error whose
    message names the format."""
    return status is not None and status >= 400 and bool(_REFUSAL.search(message))


def next_form(form: str) -> str | None:
    """The form to try after ``form`` is refused (None after the prompt alone)."""
    index = FORMS.index(form)
    return FORMS[index + 1] if index + 1 < len(FORMS) else None
