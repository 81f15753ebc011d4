"""The ExploRLLM tabletop tasks, declared once: the simulator registers its envs from this list,
and the trainer, ``lgrl train``/``eval`` and ``lgrl tasks`` read it (no torch or simulator import,
so ``--help`` and the listing stay light)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TabletopTask:
    task_id: str
    #: The command's form (the episode's letter and bowl fill the brackets).
    instruction: str
    #: RL steps per episode (each step is one pick or one place primitive).
    episode_steps: int
    #: ExploRLLM's name for it: the short- (SH) or long-horizon (LH) task.
    horizon: str
    #: What the code-writing LLM is told the task asks (the episode's own letter and bowl reach
    #: the code as ``state.targets``, the interpreted command).
    code_instruction: str


PLACE_LETTER_IN_BOWL = TabletopTask(
    "PlaceLetterInBowl-v1",
    "Pick the [letter] and place it in the [color] bowl",
    episode_steps=10,
    horizon="SH",
    code_instruction="Pick the [letter] and place it in the [color] bowl (which letter and "
    "which bowl: see state.targets)",
)
LETTERS_TO_BOWLS = TabletopTask(
    "LettersToBowls-v1",
    "Put all letters in the bowl of the corresponding color",
    episode_steps=20,
    horizon="LH",
    code_instruction="Put all letters in the bowl of the corresponding color",
)
TABLETOP_TASKS = {t.task_id: t for t in (PLACE_LETTER_IN_BOWL, LETTERS_TO_BOWLS)}


def listing() -> list[dict[str, object]]:
    """The tasks as ``lgrl tasks --json`` lists them."""
    return [
        {
            "id": t.task_id,
            "method": "explorllm",
            "instruction": t.instruction,
            "episode_steps": t.episode_steps,
            "horizon": t.horizon,
        }
        for t in TABLETOP_TASKS.values()
    ]
