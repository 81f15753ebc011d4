"""The shipped plan sets, named without importing the planning stack (the CLI lists them).

``reference``: plans written by the lgrl developers, one per task. ``gpt4o``: the GPT-4o answers
LLM-TALE's authors trained on, translated by :mod:`lgrl.planning.llm_tale` (six tasks), in
``plans/gpt4o/``.
"""

from __future__ import annotations

PLAN_SETS = ("reference", "gpt4o")
DEFAULT_PLAN_SET = "reference"
