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
        """``schema`` as sent: without string length bounds (:func:`without_string_lengths`)."""
        wire = without_string_lengths(schema)
        return cls(name, json.dumps(wire, sort_keys=True, separators=(",", ":")))

    @property
    def schema(self) -> dict[str, Any]:
        value: dict[str, Any] = json.loads(self.schema_json)
        return value


#: String length bounds, dropped from a schema before it is sent.
_STRING_LENGTHS = ("minLength", "maxLength")
#: Keywords whose value maps names (which may be anything) to schemas.
_NAMED_SCHEMAS = ("properties", "$defs", "definitions", "patternProperties")


def without_string_lengths(schema: Any) -> Any:
    """``schema`` with no ``minLength``/``maxLength`` anywhere. llama.cpp turns a length bound into
    one nested grammar rule per character: a description's 300 (``planning.schemas``) exceeds its
    grammar depth limit of 256, the grammar fails to parse, and llama-cpp-python's server 0.3.38
    then dies (measured). Nothing is lost: the answer's lengths are checked when it is validated,
    and a violation is re-asked like any other."""
    if isinstance(schema, list):
        return [without_string_lengths(value) for value in schema]
    if not isinstance(schema, dict):
        return schema
    out: dict[str, Any] = {}
    for key, value in schema.items():
        if key in _NAMED_SCHEMAS and isinstance(value, dict):  # names are not keywords
            out[key] = {name: without_string_lengths(sub) for name, sub in value.items()}
        elif key not in _STRING_LENGTHS:
            out[key] = without_string_lengths(value)
    return out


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
