"""Find the JSON value in an LLM reply: plain, inside a ```json fence, or embedded in prose.

Replies are untrusted text, so they are only ever parsed as data with :mod:`json`, never evaluated.
"""

from __future__ import annotations

import json
import re
from typing import Any

from lgrl.jsontext import undecodable

_FENCE = re.compile(r"```[ \t]*([A-Za-z0-9_-]*)[ \t]*\r?\n(.*?)```", re.DOTALL)
_DECODER = json.JSONDecoder()


class NoJSONError(ValueError):
    """The reply holds no parseable JSON object or array; the message says what was wrong."""


def extract_json(text: str) -> Any:
    """The first JSON object (or array) in ``text``.

    Tried in order: the whole text; fenced code blocks (``json``-labelled ones first); the first
    position in the prose where a complete object or array decodes.
    """
    stripped = text.strip()
    if not stripped:
        raise NoJSONError("the reply is empty; expected a JSON object")
    first_error: json.JSONDecodeError | None = None
    for candidate in _candidates(stripped):
        try:
            return json.loads(candidate)
        except json.JSONDecodeError as err:
            first_error = first_error or err
        except (RecursionError, ValueError) as err:  # decodes as JSON, but not into Python
            raise NoJSONError(f"invalid JSON: {undecodable(err)}") from None
    embedded = _embedded(stripped)
    if embedded is not None:
        return embedded
    if first_error is not None and stripped[:1] in "{[`":
        raise NoJSONError(f"invalid JSON: {first_error}")
    raise NoJSONError("no JSON object found in the reply")


def _candidates(text: str) -> list[str]:
    fences = _FENCE.findall(text)
    labelled = [body for lang, body in fences if lang.lower() == "json"]
    others = [body for lang, body in fences if lang.lower() != "json"]
    return [text, *labelled, *others]


def _embedded(text: str) -> Any | None:
    """The first complete object (preferred) or array found by decoding at each opening bracket."""
    for opener in "{[":
        start = text.find(opener)
        while start != -1:
            try:
                value, _ = _DECODER.raw_decode(text, start)
                return value
            except json.JSONDecodeError:
                start = text.find(opener, start + 1)
            except (RecursionError, ValueError) as err:
                raise NoJSONError(f"invalid JSON: {undecodable(err)}") from None
    return None
