"""Why well-formed JSON text did not become Python data, for the messages of every JSON reader
of untrusted text (LLM replies, plan files)."""

from __future__ import annotations


def undecodable(err: RecursionError | ValueError) -> str:
    """Python's recursion limit (nesting some thousand levels deep) or its 4300-digit limit on
    integers: both are refusals of the text, not bugs, and ``json`` raises them as such."""
    if isinstance(err, RecursionError):
        return "nested too deeply"
    if "integer string conversion" in str(err):
        return "an integer longer than Python converts (4300 digits)"
    return str(err)
