"""Find the JSON value in an LLM reply: plain, inside a ```json fence, or embedded in prose.

Replies are untrusted text, so they are only ever parsed as data with :mod:`json`, never evaluated.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

from lgrl.jsontext import undecodable, unique_keys

_FENCE = re.compile(r"```[ \t]*([A-Za-z0-9_-]*)[ \t]*\r?\n(.*?)```", re.DOTALL)
#: An object with a key twice is refused (re-asked), not read with the last value winning.
_DECODER = json.JSONDecoder(object_pairs_hook=unique_keys)
T = TypeVar("T")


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
            return _into_python(_DECODER.decode, candidate)
        except json.JSONDecodeError as err:
            first_error = first_error or err
    embedded = _embedded(stripped)
    if embedded is not None:
        return embedded
    if first_error is not None and stripped[:1] in "{[`":
        raise NoJSONError(f"invalid JSON: {first_error}")
    raise NoJSONError("no JSON object found in the reply")


def _into_python(decode: Callable[..., T], *args: Any) -> T:
    """``decode(*args)``; JSON that decodes but not into Python (nested past the recursion
    limit, an integer past Python's digit limit) becomes a NoJSONError naming why. Malformed
    JSON (json.JSONDecodeError) passes through for the caller to try the next candidate."""
    try:
        return decode(*args)
    except json.JSONDecodeError:
        raise
    except (RecursionError, ValueError) as err:
        raise NoJSONError(f"invalid JSON: {undecodable(err)}") from None


def _candidates(text: str) -> list[str]:
    fences = _FENCE.findall(text)
    labelled = [body for lang, body in fences if lang.lower() == "json"]
    others = [body for lang, body in fences if lang.lower() != "json"]
    return [text, *labelled, *others]


def _embedded(text: str) -> Any | None:
    """The first complete object (preferred) or array found by decoding at each opening bracket.
    A second, different object after it makes the reply ambiguous (which one did the model
    mean?): refused, so that it is asked for one."""
    for opener in "{[":
        start = text.find(opener)
        while start != -1:
            try:
                value, end = _into_python(_DECODER.raw_decode, text, start)
            except json.JSONDecodeError:
                start = text.find(opener, start + 1)
                continue
            if any(other != value for other in _objects_after(text, end)):
                raise NoJSONError(
                    "the reply holds more than one JSON object; answer with exactly one"
                )
            return value
    return None


def _objects_after(text: str, start: int) -> Iterator[Any]:
    """Each complete JSON object that starts after ``start``."""
    position = text.find("{", start)
    while position != -1:
        try:
            value, end = _DECODER.raw_decode(text, position)
        except (RecursionError, ValueError):  # JSONDecodeError among them: not an object here
            position = text.find("{", position + 1)
            continue
        yield value
        position = text.find("{", end)
