"""Check that planner output only names what exists in the scene.

Each function returns a list of problems in words (empty = valid), phrased so that they can be sent
back to the LLM as they are and still make sense in a one-line error.
"""

from __future__ import annotations

from collections.abc import Sequence

from lgrl.envs.scene import DEFAULT_AXIS, WORLD_AXES, SceneDescription
from lgrl.planning.schemas import (
    PickCall,
    PickSpec,
    PickStep,
    Plan,
    TransportCall,
    TransportMode,
    TransportSpec,
)


def ref_object(ref: str) -> str:
    """``'Peg.head'`` -> ``'Peg'``; a world axis has no object (``''``)."""
    return ref.partition(".")[0] if "." in ref else ""


def _object_problem(scene: SceneDescription, name: str, where: str) -> list[str]:
    if name in scene.object_names():
        return []
    return [f"{where}: unknown object {name!r}; objects are {', '.join(scene.object_names())}"]


def keypoint_problems(
    scene: SceneDescription, ref: str, where: str, owner: str | None = None
) -> list[str]:
    """``ref`` must be ``Object.keypoint`` of the scene (of ``owner`` when given)."""
    obj, _, kp = ref.partition(".")
    if not kp:
        return [f"{where}: {ref!r} is not of the form Object.keypoint"]
    if problems := _object_problem(scene, obj, where):
        return problems
    keypoints = scene.object(obj).keypoints
    if kp not in keypoints:
        return [f"{where}: {obj} has no keypoint {kp!r}; its keypoints are {', '.join(keypoints)}"]
    if owner is not None and obj != owner:
        return [f"{where}: {ref!r} must be a keypoint of {owner}, not of {obj}"]
    return []


def axis_problems(
    scene: SceneDescription,
    ref: str,
    where: str,
    owners: Sequence[str] | None = None,
    allow_world: bool = True,
    allow_default: bool = False,
) -> list[str]:
    """``ref`` must be a world axis, ``DEFAULT`` or ``Object.axis`` (of one of ``owners``)."""
    if ref == DEFAULT_AXIS:
        return [] if allow_default else [f"{where}: DEFAULT is not allowed here"]
    if ref in WORLD_AXES:
        return (
            [] if allow_world else [f"{where}: {ref} is a world axis; name an axis of {owners[0]}"]
        )
    obj, _, axis = ref.partition(".")
    if not axis:
        return [
            f"{where}: {ref!r} is neither a world axis ({', '.join(WORLD_AXES)}) nor Object.axis"
        ]
    if problems := _object_problem(scene, obj, where):
        return problems
    axes = scene.object(obj).axes
    if axis not in axes:
        known = ", ".join(axes) if axes else "none"
        return [f"{where}: {obj} has no axis {axis!r}; its axes are {known}"]
    if owners is not None and obj not in owners:
        allowed = " or ".join(owners) + (" or a world axis" if allow_world else "")
        return [f"{where}: {ref!r} must be an axis of {allowed}"]
    return []


def task_plan_problems(
    scene: SceneDescription, calls: Sequence[PickCall | TransportCall]
) -> list[str]:
    """Objects exist, and a transport moves the object currently held (picked, not yet placed)."""
    problems: list[str] = []
    held: str | None = None
    for i, call in enumerate(calls):
        where = f"step {i + 1} {call.signature()}"
        problems += _object_problem(scene, call.object, where)
        if isinstance(call, PickCall):
            if held is not None:
                problems.append(f"{where}: the gripper still holds {held}; place it first")
            held = call.object
            continue
        problems += _object_problem(scene, call.target, where)
        if call.target == call.object:
            problems.append(f"{where}: an object cannot be transported onto itself")
        if held != call.object:
            problems.append(f"{where}: {call.object} is not held; pick it first")
        if call.mode is TransportMode.PLACE:
            held = None
    return problems


def pick_spec_problems(scene: SceneDescription, call: PickCall, spec: PickSpec) -> list[str]:
    where = call.signature()
    return (
        keypoint_problems(scene, spec.position, f"{where} position", owner=call.object)
        + axis_problems(scene, spec.z_axis, f"{where} z_axis", allow_default=True)
        + axis_problems(scene, spec.x_axis, f"{where} x_axis", allow_default=True)
    )


def transport_spec_problems(
    scene: SceneDescription, call: TransportCall, spec: TransportSpec
) -> list[str]:
    where = call.signature()
    problems = keypoint_problems(
        scene, spec.object_keypoint, f"{where} object_keypoint", call.object
    )
    problems += keypoint_problems(
        scene, spec.target_keypoint, f"{where} target_keypoint", call.target
    )
    for i, (obj_axis, target_axis) in enumerate(spec.aligned_axes):
        pair = f"{where} aligned_axes[{i}]"
        problems += axis_problems(
            scene, obj_axis, f"{pair} object axis", [call.object], allow_world=False
        )
        problems += axis_problems(scene, target_axis, f"{pair} target axis", [call.target])
    problems += axis_problems(scene, spec.approach_axis, f"{where} approach_axis", [call.target])
    return problems


def plan_problems(scene: SceneDescription, plan: Plan) -> list[str]:
    """Everything above, for a whole stored plan."""
    problems = []
    if plan.task != scene.task_id:
        problems.append(f"the plan is for task {plan.task!r}, the scene is {scene.task_id!r}")
    problems += task_plan_problems(scene, plan.primitives)
    for step in plan.primitives:
        for alt in step.alternatives:
            if isinstance(step, PickStep):
                problems += pick_spec_problems(scene, step, alt.spec)
            else:
                problems += transport_spec_problems(scene, step, alt.spec)
    return problems
