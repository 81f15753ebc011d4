"""What ``lgrl train --dry-run`` prints, for every method (ExploRLLM's config too): the resolved
config, with the section of the learner that runs and no other learner's."""

from __future__ import annotations

import json
from typing import Any


def print_config(resolved: dict[str, Any], as_json: bool) -> int:
    """A run's resolved config, as JSON or as ``section.key = value`` lines."""
    if as_json:
        print(json.dumps(resolved, indent=2, default=str))
        return 0
    for section, value in resolved.items():
        if isinstance(value, dict):
            for key, item in value.items():
                print(f"{section}.{key} = {item!r}")
        else:
            print(f"{section} = {value!r}")
    return 0
