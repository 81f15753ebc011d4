"""What Text2Reward's reward-writing LLM is told about a task beyond its scene: Text2Reward's own
registry, so that neither the generic task adapter nor the generic field code knows any task.

Per task id: the extra state entries the LLM is not shown (a penalised limit the planners are not
told about either), what each shown entry means (units), and the success condition in words. A
task declares its entry in its own file with :func:`register_reward_notes`; ManiSkill's tasks,
whose adapters lgrl ships, have theirs here. A task without one is described by its state's
shapes alone.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from lgrl.registration import DuplicateRegistrationError


@dataclass(frozen=True)
class RewardNotes:
    #: Extra state entries the reward-writing LLM is not shown.
    hidden_fields: tuple[str, ...] = ()
    #: Extra state entry -> its meaning, with units.
    field_notes: Mapping[str, str] = field(default_factory=dict)
    #: The success condition in words (None: not stated).
    success_condition: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "field_notes", MappingProxyType(dict(self.field_notes)))


_CUBE_HALF_SIZE = "m: half the edge length of the cube(s)"
_NOTES: dict[str, RewardNotes] = {
    "PickCube-v1": RewardNotes(
        field_notes={
            "goal_pos": "m, world frame: the goal point (the same as goal.position)",
            "cube_half_size": _CUBE_HALF_SIZE,
        }
    ),
    "StackCube-v1": RewardNotes(field_notes={"cube_half_size": _CUBE_HALF_SIZE}),
    "PegInsertionSide-v1": RewardNotes(
        field_notes={
            "peg_half_size": "m: the peg's half extents (half its length, then half its two "
            "widths)",
            "hole_pose": "world pose of the hole's centre: position (m) then quaternion (w, x, y, "
            "z)",
            "hole_radius": "m: half the side of the square hole (the peg's half width plus "
            "clearance)",
        }
    ),
}


def register_reward_notes(task_id: str, notes: RewardNotes, *, replace: bool = False) -> None:
    """Declare ``task_id``'s notes. The same notes again (a task file imported once more, as every
    CPU worker does) change nothing; other notes under a taken id are refused in one line unless
    ``replace=True``."""
    existing = _NOTES.get(task_id)
    if existing is not None and existing != notes and not replace:
        raise DuplicateRegistrationError(
            f"Text2Reward notes for {task_id} are already registered with other content; pass "
            "replace=True to replace them"
        )
    _NOTES[task_id] = notes


def reward_notes(task_id: str) -> RewardNotes:
    return _NOTES.get(task_id, RewardNotes())
