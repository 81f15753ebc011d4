"""Find the code in an LLM reply: a fenced block, or the whole reply if it is bare Python.

The reply is untrusted text: it is only searched here, never run; what is found goes to the
sandbox's static check next.
"""

from __future__ import annotations

import ast
import re

from lgrl.text2reward.description import ENTRY

_FENCE = re.compile(r"```[ \t]*(?P<lang>[A-Za-z0-9_+-]*)[^\n]*\n(?P<body>.*?)(?:```|\Z)", re.DOTALL)
_PYTHON_LABELS = frozenset({"", "python", "py", "python3"})


class NoCodeError(ValueError):
    """The reply holds no code defining the entry function; the message says what was found."""


def extract_code(reply: str, entry: str = ENTRY, signature: str = "(env, action)") -> str:
    """The code that defines ``entry`` (default: the reward's ``compute_dense_reward``).

    Tried in order: fenced blocks labelled Python (or unlabelled) that define the function, then
    any other fenced block that does, then the whole reply when it parses as Python and defines it.
    An unclosed last fence (a reply cut off by a token limit) counts as a block; the static check
    then reports where it breaks.
    """
    defines_entry = re.compile(rf"^\s*def\s+{re.escape(entry)}\s*\(", re.MULTILINE)
    text = reply.strip()
    if not text:
        raise NoCodeError("the reply is empty; expected a ```python code block")
    blocks = [(m["lang"].lower(), m["body"]) for m in _FENCE.finditer(text)]
    python = [body for lang, body in blocks if lang in _PYTHON_LABELS]
    others = [body for lang, body in blocks if lang not in _PYTHON_LABELS]
    for body in python + others:
        if defines_entry.search(body):
            return body.strip("\n") + "\n"
    if not blocks and defines_entry.search(text) and _parses(text):
        return text + "\n"
    found = f"{len(blocks)} code block(s), none" if blocks else "no code block"
    raise NoCodeError(
        f"the reply has {found} defining {entry}{signature}; reply with one ```python block"
    )


def _parses(text: str) -> bool:
    try:
        ast.parse(text)
    except (SyntaxError, ValueError):
        return False
    return True
