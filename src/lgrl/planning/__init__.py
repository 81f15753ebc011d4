"""LGRL planning: LLM planners (task, modality, affordance), plan schemas, plans and their files.
Names are loaded on first use, so importing the package is cheap."""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "LLMPlanner": "lgrl.planning.planners",
    "PlanningError": "lgrl.planning.planners",
    "Plan": "lgrl.planning.plan",
    "Provenance": "lgrl.planning.schemas",
    "PlanFileError": "lgrl.planning.store",
    "load_plan": "lgrl.planning.store",
    "plan_to_json": "lgrl.planning.store",
    "save_plan": "lgrl.planning.store",
    "validate_plan": "lgrl.planning.store",
    "render_plan": "lgrl.planning.text",
    "render_scene": "lgrl.planning.text",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'lgrl.planning' has no attribute {name!r}")
    return getattr(import_module(_EXPORTS[name]), name)
