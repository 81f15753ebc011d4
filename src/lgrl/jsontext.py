"""Why well-formed JSON text did not become Python data, for the messages of every JSON reader
of untrusted text (LLM replies, plan files)."""

from __future__ import annotations

from typing import Any


class DuplicateKeyError(ValueError):
    """A JSON object with one key twice: readers differ on which value wins (Python's json
    takes the last silently), so a file or answer that has one says two things at once."""


def unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``json.loads``'s ``object_pairs_hook`` refusing an object with a key twice."""
    found: dict[str, Any] = {}
    for key, value in pairs:
        if key in found:
            raise DuplicateKeyError(f"the key {key!r} appears twice in one object; keep one")
        found[key] = value
    return found


def undecodable(err: RecursionError | ValueError) -> str:
    """Python's recursion limit (nesting some thousand levels deep) or its 4300-digit limit on
    integers: both are refusals of the text, not bugs, and ``json`` raises them as such."""
    if isinstance(err, RecursionError):
        return "nested too deeply"
    if "integer string conversion" in str(err):
        return "an integer longer than Python converts (4300 digits)"
    return str(err)
