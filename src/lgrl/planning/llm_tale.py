"""LLM-TALE's cached GPT-4o answers, translated into lgrl plans: the ``gpt4o`` plan set.

The paper's authors trained on GPT-4o answers that their public repository (``llm-tale/llm_tale``,
``cache/<task>_code_gpt-4o.pkl``) stores. ``plans/gpt4o/llm_tale_answers.json`` holds the six of
them (no umbrella plan exists there) decoded to JSON without unpickling: nested dicts of strings,
equal to the pickles key for key. This module reads those answers as data (the ``code`` lines are
matched by a pattern, never evaluated) and writes each as an lgrl plan, keeping what the
answer says, including its mistakes: a wrong plan is what the residual exists for.

Field by field, as LLM-TALE's executor reads it:

- ``code``: ``robot.pick(X)`` is a pick, ``robot.transport(X, Y, 'MODE')`` a transport; its
  ``PLACE`` and ``INSERT`` modes are ours, anything else is ``DEFAULT``. ``task_plan`` is prose the
  executor never reads; it is dropped.
- ``aff_space``: the pick's alternatives come from ``pick``, the transport's from ``place``.
- A pick's ``gripper position`` / ``gripper ori z_axis`` / ``gripper ori x_axis`` are our
  ``position`` / ``z_axis`` / ``x_axis``; both projects' gripper x runs along the jaws (the
  fingers close along y). LLM-TALE's DEFAULT x is a fixed top-down hand with the fingers closing
  along world y, whatever the object's yaw; ours is the object's face axis nearest the hand's
  current x. DEFAULT stays DEFAULT: LLM-TALE's fixed hand is a 90° turn of the wrist from this
  robot's rest pose (fingers closing along world x), which our executor's pick does not complete
  on StackCube (the wrist stalls, measured), and the mistake under study is the placement.
- A transport's ``"Obj.kp": "Target.kp"`` entry is our keypoint pair, an ``"Obj.axis":
  "Target.axis"`` entry an aligned-axes pair. ``orientation: TRANSLATION`` keeps the hand's
  orientation, and ``DEFAULT`` returns it to the top-down hand the pick already holds: both are
  "no aligned axes". ``transportation axis`` is our approach axis; LLM-TALE's pre-goal lies the
  held object's largest size back along it (4 cm for a cube, our ``pre_place_distance``).
  ``None`` means no pre-goal: the DEFAULT mode's straight move, which has no approach phase, so
  the axis named for it (``ABSOLUTE_VERTICAL``) is not used. ``Comments`` is dropped.

Names differ between the projects' scenes; each task's :data:`RENAMES` entry maps LLM-TALE's names
to this scene's and says why, and the plan's provenance records every rename it used.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from importlib.resources import files
from typing import Any

from lgrl.errors import LgrlError

GPT4O_DIR = "gpt4o"
ANSWERS_FILE = "llm_tale_answers.json"
SOURCE = (
    "llm-tale/llm_tale, cache/{key}_code_gpt-4o.pkl (GPT-4o answers cached by the paper's authors)"
)
#: The approach axis written for LLM-TALE's ``transportation axis: None`` (a DEFAULT-mode move has
#: no approach phase, so it is never used).
NO_APPROACH = "ABSOLUTE_VERTICAL"
_CODE = re.compile(r"^robot\.(pick|transport)\(\s*(\w+)\s*(?:,\s*(\w+)\s*,\s*'(\w+)'\s*)?\)$")


class TranslationError(LgrlError, ValueError):
    """An LLM-TALE answer that does not have the shape its executor reads."""


@dataclass(frozen=True)
class Rename:
    """One LLM-TALE name and this scene's name for it; ``within`` limits it to a primitive."""

    theirs: str
    ours: str
    why: str
    within: str | None = None


@dataclass(frozen=True)
class TaskTranslation:
    task: str
    #: The answers' key (LLM-TALE's task name).
    key: str
    instruction: str
    renames: tuple[Rename, ...]


RENAMES: dict[str, TaskTranslation] = {
    t.task: t
    for t in (
        TaskTranslation(
            "PickCube-v1",
            "pickcube",
            "Pick up the cube and move it to the goal position.",
            (
                Rename("CubeA", "Cube", "PickCube's only cube is called Cube here"),
                Rename("target", "Goal", "the goal marker is called Goal here"),
            ),
        ),
        TaskTranslation(
            "StackCube-v1",
            "stackcube",
            "Pick up the red cube A and stack it on top of the green cube B.",
            (),
        ),
        TaskTranslation(
            "PegInsertionSide-v1",
            "peginsert",
            "Pick up the peg and insert its head into the hole in the box from the side.",
            (
                Rename(
                    "Peg.head",
                    "Peg.near_end",
                    "LLM-TALE's Peg.head lies 0.6 of the half-length towards the head and its "
                    "pick grasps at the point mirrored through the centre (2 c - k): near the end",
                    "pick",
                ),
                Rename(
                    "Peg.end",
                    "Peg.near_head",
                    "mirrored through the centre by LLM-TALE's pick, as Peg.head is",
                    "pick",
                ),
                Rename(
                    "Peg.head",
                    "Peg.near_head",
                    "LLM-TALE's Peg.head is 0.6 of the half-length from the centre, not the tip",
                    "transport",
                ),
                Rename("Hole.major_axis", "Hole.insertion_axis", "the hole's x, its depth"),
                Rename(
                    "Peg.minor_axis",
                    "Peg.z_axis",
                    "with the major axes aligned, aligning the minor (y) axes aligns the z axes",
                ),
                Rename("Hole.minor_axis", "Hole.z_axis", "as Peg.minor_axis"),
            ),
        ),
        TaskTranslation(
            "PutBoxInCupboard-v1",
            "putbox",
            "Put the box in the cupboard.",
            (
                Rename("chocolate_box", "Box", "the food box is called Box here"),
                Rename(
                    "chocolate_box.major_axis",
                    "Box.width_axis",
                    "LLM-TALE's box major axis is horizontal (its side grasp approaches along "
                    "it); the box's wide horizontal side here",
                ),
                Rename("chocolate_box.z_axis", "Box.height_axis", "the standing box's vertical"),
                Rename("cupboard", "Cupboard", "capitalised here"),
                Rename("cupboard.centroid", "Cupboard.inside", "the placing point in the shelf"),
                Rename(
                    "cupboard.plane_vertical",
                    "Cupboard.insertion_axis",
                    "the normal of the cupboard's opening",
                ),
            ),
        ),
        TaskTranslation(
            "TakeLidOffSaucepan-v1",
            "takelid",
            "Take the lid off the saucepan.",
            (Rename("Lid.lid_handle", "Lid.knob", "the lid's handle is its knob here"),),
        ),
        TaskTranslation(
            "OpenDrawer-v1",
            "opendrawer",
            "Open the drawer.",
            (
                Rename(
                    "drawer_handle", "Drawer", "the handle moves with the drawer, one part here"
                ),
                Rename("drawer.drawer_handle", "Drawer.handle", "the drawer's handle"),
                Rename(
                    "drawer.drawer_handle.major_axis",
                    "Drawer.handle_axis",
                    "the handle bar's long axis",
                ),
                Rename(
                    "drawer.plane_vertical",
                    "Drawer.pull_axis",
                    "the normal of the drawer's front, along which it slides",
                ),
                Rename("target_position", "Cabinet", "the opened handle's point is the cabinet's"),
                Rename(
                    "target_position.centroid",
                    "Cabinet.handle_opened",
                    "where the handle is with the drawer open",
                ),
            ),
        ),
    )
}


def answers() -> dict[str, Any]:
    """The decoded LLM-TALE answers, by LLM-TALE task name."""
    path = files("lgrl.planning").joinpath("plans", GPT4O_DIR, ANSWERS_FILE)
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))["plans"]
    return data


class _Namer:
    """Applies a task's renames to one primitive's references and records the ones used."""

    def __init__(self, translation: TaskTranslation):
        self.translation = translation
        self.used: dict[str, Rename] = {}

    def __call__(self, ref: str, within: str) -> str:
        for exact in (True, False):
            for r in self.translation.renames:
                if r.within not in (None, within):
                    continue
                if exact and ref == r.theirs:
                    self.used[f"{within}:{r.theirs}"] = r
                    return r.ours
                head, dot, tail = ref.partition(".")
                if not exact and dot and head == r.theirs and "." not in r.theirs:
                    self.used[f"{within}:{r.theirs}"] = r
                    return f"{r.ours}.{tail}"
        return ref


def _pick_spec(answer: dict[str, str], name: _Namer) -> dict[str, str]:
    try:
        return {
            "position": name(answer["gripper position"], "pick"),
            "z_axis": name(answer["gripper ori z_axis"], "pick"),
            "x_axis": name(answer["gripper ori x_axis"], "pick"),
        }
    except KeyError as err:
        raise TranslationError(f"a pick affordance lacks {err.args[0]!r}") from None


def _transport_spec(answer: dict[str, str], name: _Namer) -> dict[str, Any]:
    pairs: list[tuple[str, str]] = []
    approach = None
    for key, value in answer.items():
        if key in ("orientation", "Comments"):
            continue  # TRANSLATION / DEFAULT: no aligned axes (module docstring)
        if key == "transportation axis":
            approach = NO_APPROACH if value == "None" else name(value, "transport")
        else:
            pairs.append((name(key, "transport"), name(value, "transport")))
    if not pairs or approach is None:
        raise TranslationError("a transport affordance lacks its keypoint pair or its axis")
    (object_keypoint, target_keypoint), aligned = pairs[0], pairs[1:]
    return {
        "object_keypoint": object_keypoint,
        "target_keypoint": target_keypoint,
        "aligned_axes": [list(p) for p in aligned],
        "approach_axis": approach,
        "offset": 0.0,
    }


def translate(task: str) -> dict[str, Any]:
    """LLM-TALE's GPT-4o answer for ``task`` as an lgrl plan (parsed JSON, not yet validated)."""
    if task not in RENAMES:
        raise TranslationError(
            f"LLM-TALE has no GPT-4o answer for {task}; the gpt4o plan set covers "
            f"{', '.join(RENAMES)}"
        )
    translation = RENAMES[task]
    answer = answers()[translation.key]
    name = _Namer(translation)
    steps: list[dict[str, Any]] = []
    for line in answer["code"].values():
        match = _CODE.match(line.strip())
        if match is None:
            raise TranslationError(f"{translation.key}: cannot read the code line {line!r}")
        kind, obj, target, mode = match.groups()
        space = answer["aff_space"]["pick" if kind == "pick" else "place"]
        alternatives = []
        for words in space.values():
            spec = answer["affordance"][words]
            made = _pick_spec(spec, name) if kind == "pick" else _transport_spec(spec, name)
            alternatives.append({"description": words, "spec": made})
        step: dict[str, Any] = {"name": kind, "object": name(obj, kind)}
        if kind == "transport":
            step["target"] = name(target, kind)
            step["mode"] = mode if mode in ("PLACE", "INSERT") else "DEFAULT"
        steps.append({**step, "alternatives": alternatives})
    provenance = {
        "source": "llm",
        "model": "gpt-4o",
        "origin": SOURCE.format(key=translation.key),
        "translated_by": "lgrl.planning.llm_tale",
        "renamed": [
            f"{key.partition(':')[2]} -> {r.ours} in {key.partition(':')[0]} ({r.why})"
            for key, r in name.used.items()
        ],
    }
    return {
        "format": 1,
        "task": task,
        "instruction": translation.instruction,
        "provenance": provenance,
        "primitives": steps,
    }
