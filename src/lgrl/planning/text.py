"""Plain-text renderings: the scene block every planner prompt starts from, and plans for people."""

from __future__ import annotations

from collections.abc import Sequence

from pydantic import BaseModel

from lgrl.envs.scene import DEFAULT_AXIS, REVERSED, WORLD_AXES, SceneDescription
from lgrl.planning.plan import Plan
from lgrl.planning.schemas import PrimitiveCall

_WORLD_AXIS_WORDS = {
    "ABSOLUTE_VERTICAL": "world up",
    "ABSOLUTE_DOWN": "world down, towards the table",
    "WORLD_X": "horizontal, away from the robot base",
    "WORLD_Y": "horizontal, to the robot's left",
}


def render_scene(scene: SceneDescription) -> str:
    """Objects with their keypoints and axes (as the exact references a plan must use)."""
    lines = [f"Task id: {scene.task_id}", "", "Objects:"]
    for obj in scene.objects:
        lines.append(f"- {obj.name} ({obj.role.value}): {obj.description}")
        if obj.joint is not None:
            joint = obj.joint
            words = f", {joint.description}" if joint.description else ""
            lines.append(
                f"  moves along a {joint.type} joint about/along {obj.name}.{joint.axis}{words}"
            )
        lines.append("  keypoints:")
        lines += [f"    {obj.name}.{name}: {words}" for name, words in obj.keypoints.items()]
        if obj.axes:
            lines.append("  axes (unit vectors attached to the object):")
            lines += [f"    {obj.name}.{name}: {words}" for name, words in obj.axes.items()]
        else:
            lines.append("  axes: none")
    lines += ["", "World axes (fixed):"]
    for name, vec in WORLD_AXES.items():
        meaning = _WORLD_AXIS_WORDS.get(name)
        lines.append(f"    {name}: {vec}" + (f", {meaning}" if meaning else ""))
    lines.append(f"    {DEFAULT_AXIS}: leave the choice of this axis to the controller")
    lines.append(
        f"A leading {REVERSED!r} reverses any world or object axis (e.g. {REVERSED}WORLD_X: "
        "horizontal, towards the robot base)."
    )
    if scene.notes:
        lines += ["", "Notes:"] + [f"- {note}" for note in scene.notes]
    return "\n".join(lines)


def render_primitives() -> str:
    """Every registered primitive as the task planner's prompt lists it."""
    from lgrl.primitives.registry import primitives

    return "\n".join(p.planner_text for p in primitives().values())


def render_calls(calls: Sequence[PrimitiveCall]) -> str:
    """Numbered primitive calls, e.g. ``1. pick(Peg)``."""
    return "\n".join(f"{i + 1}. {call.signature()}" for i, call in enumerate(calls))


def describe_spec(call: PrimitiveCall, spec: BaseModel) -> str:
    """One line per pose spec, in the words of the call's primitive."""
    from lgrl.primitives.registry import primitive_of

    return primitive_of(call).describe_spec(spec)


def render_plan(plan: Plan) -> str:
    """The plan for reading: provenance, then each primitive with its alternatives."""
    prov = plan.provenance
    who = ", ".join(
        f"{k}: {v}" for k, v in prov.model_dump(exclude_none=True).items() if isinstance(v, str)
    )
    lines = [f"Plan for {plan.task} ({who})", f"Instruction: {plan.instruction}"]
    for i, step in enumerate(plan.primitives):
        count = len(step.alternatives)
        lines.append(f"{i + 1}. {step.signature()}: {count} alternative{'s' if count != 1 else ''}")
        for j, alt in enumerate(step.alternatives):
            lines.append(f"   {chr(ord('a') + j)}) {alt.description}")
            lines.append(f"      {describe_spec(step, alt.spec)}")
    return "\n".join(lines)
