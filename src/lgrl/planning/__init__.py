"""LGRL planning: LLM planners (task, modality, affordance), plan schemas and files, and the parser
from symbolic pose specs to batched goal poses."""

from lgrl.planning.parser import TransportGoal, grasp_offset, pick_goal, transport_goal
from lgrl.planning.planners import LLMPlanner, PlanningError
from lgrl.planning.schemas import (
    PickAlternative,
    PickSpec,
    PickStep,
    Plan,
    Provenance,
    TransportAlternative,
    TransportMode,
    TransportSpec,
    TransportStep,
)
from lgrl.planning.store import PlanFileError, load_plan, plan_to_json, save_plan, validate_plan
from lgrl.planning.text import render_plan, render_scene

__all__ = [
    "LLMPlanner",
    "PickAlternative",
    "PickSpec",
    "PickStep",
    "Plan",
    "PlanFileError",
    "PlanningError",
    "Provenance",
    "TransportAlternative",
    "TransportGoal",
    "TransportMode",
    "TransportSpec",
    "TransportStep",
    "grasp_offset",
    "load_plan",
    "pick_goal",
    "plan_to_json",
    "render_plan",
    "render_scene",
    "save_plan",
    "transport_goal",
    "validate_plan",
]
