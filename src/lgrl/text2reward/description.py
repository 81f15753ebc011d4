"""The Pythonic environment abstraction shown to the LLM: classes, attributes and a signature only.

Rendered from :class:`~lgrl.text2reward.fields.EnvAbstraction` (never listed by hand), so every
attribute the text names is one the reward state holds, with the shape its comment states. The text
is valid Python, which lets a test parse it and compare it with the state.
"""

from __future__ import annotations

from lgrl.control.ee import POSITION_SCALE, ROTATION_SCALE
from lgrl.text2reward.fields import EnvAbstraction, FieldGroup, RewardField
from lgrl.text2reward.task_notes import reward_notes

#: The function the reward code defines, and its parameters (the sandbox passes them by name).
ENTRY = "compute_dense_reward"
PARAMETERS = ("env", "action")


def shape_text(shape: tuple[int, ...]) -> str:
    """``(N, 3)`` for a per-env shape ``(3,)``; ``(N,)`` for one number per env."""
    return "(N,)" if not shape else f"(N, {', '.join(str(d) for d in shape)})"


def describe(abstraction: EnvAbstraction) -> str:
    """The whole description: an ``Array`` alias, one class per group, ``Env``, the signature."""
    parts = [
        "import numpy",
        "Array = numpy.ndarray  # float32; the first dimension is N, the number of parallel envs",
    ]
    parts += [_render_class(group) for group in abstraction.groups]
    parts.append(_render_env(abstraction))
    parts.append(_render_signature(abstraction))
    return "\n\n\n".join(parts) + "\n"


def success_condition(abstraction: EnvAbstraction) -> str | None:
    """The task's success condition in words, when its Text2Reward notes state one."""
    text = reward_notes(abstraction.adapter.task_id).success_condition
    return text.strip() if text and text.strip() else None


def _render_class(group: FieldGroup) -> str:
    lines = [f"class {group.class_name}:", f'    """{_docstring(group.doc)}"""', ""]
    lines += [_render_field(field) for field in group.fields]
    return "\n".join(lines)


def _render_field(field: RewardField) -> str:
    return f"    {field.name}: Array  # {shape_text(field.shape)} {field.note}"


def _render_env(abstraction: EnvAbstraction) -> str:
    adapter = abstraction.adapter
    scene = adapter.scene()
    doc = [
        f"{adapter.task_id}: {scene.instruction}",
        "",
        "N copies of the task run side by side; every attribute holds all N of them.",
        "World frame: metres, z points up, the table's surface is at z = 0.",
    ]
    doc += [f"Note: {note}" for note in scene.notes]
    if (condition := success_condition(abstraction)) is not None:
        doc.append(f"Success: {condition}")
    body = "\n".join(f"    {_docstring(line)}".rstrip() for line in doc).lstrip()
    lines = ["class Env:", f'    """{body}\n    """', ""]
    lines += [f"    {g.attribute}: {g.class_name}" for g in abstraction.groups]
    return "\n".join(lines)


def _render_signature(abstraction: EnvAbstraction) -> str:
    robot = abstraction.adapter.robot
    pos, rot = robot.position_slice, robot.rotation_slice
    g = robot.gripper_index
    env, action = PARAMETERS
    return "\n".join(
        [
            f"def {ENTRY}({env}: Env, {action}: Array) -> Array:",
            f'    """{action}: (N, {robot.action_dim}) the action just taken, each entry in [-1, 1]:',
            f"    [{pos.start}:{pos.stop}] TCP position change in the world frame (1.0 = "
            f"{POSITION_SCALE:g} m),",
            f"    [{rot.start}:{rot.stop}] rotation vector change (1.0 = {ROTATION_SCALE:g} rad),",
            f"    [{g}] gripper command ({robot.gripper_open:+g} open, {robot.gripper_closed:+g} "
            "closed).",
            f"    {env}: the state after the action. Returns the (N,) dense reward of this step.",
            '    """',
        ]
    )


def _docstring(text: str) -> str:
    """Text that cannot end the docstring it is placed in."""
    return text.replace("\\", "\\\\").replace('"""', "'''")
