"""One line of plain text: the check for names and texts that are echoed where a newline would
forge a line and an escape would rewrite the terminal (LLM answers, a model's name)."""

from __future__ import annotations

import unicodedata


def first_control_character(text: str) -> str | None:
    """The first control character (newline, tab, escape, NUL, ...) in ``text``, else None."""
    return next((c for c in text if unicodedata.category(c) == "Cc"), None)
