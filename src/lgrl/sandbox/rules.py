"""What the sandbox refuses, in words for a prompt: rendered from the allow-list, so every prompt
that asks an LLM for sandboxed code states exactly what the sandbox accepts."""

from __future__ import annotations

from lgrl.sandbox.allowlist import ALLOWED_BUILTINS


def unavailable_rule() -> str:
    return (
        "Not available: classes, try/except, with, raise, global/nonlocal, generators, "
        "decorators, print, files and the network, and any name or attribute that starts with "
        f"an underscore. Builtins available: {', '.join(sorted(ALLOWED_BUILTINS))}."
    )
