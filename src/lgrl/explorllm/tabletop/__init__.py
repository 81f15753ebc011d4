"""ExploRLLM's letters-and-bowls tabletop in ManiSkill3: ``PlaceLetterInBowl-v1``, ``LettersToBowls-v1``.

Everything is built from code (:mod:`.scene`): a static table, thin letters made of box strokes
(:mod:`lgrl.explorllm.letters`), kinematic coloured bowls (a flat disc plus a ring wall of boxes)
and a floating kinematic suction cup. There is no arm: the paper's action space is one pick or one
place per RL step at a top-down position, so an arm's motion adds simulation time and no decision.
This is a documented simplification.

One RL step is one primitive (:mod:`.suction`). ``env.step(action)`` takes a float tensor
``(num_envs, 3)`` (or ``(3,)``) holding ``(k, x, y)``: ``k < 0.5`` picks, ``k >= 0.5`` places, at
world ``(x, y)`` in metres on the table (table top at z = 0). ``env.unwrapped.execute(k, xy)`` runs
the same primitives without the observation and reward, and returns what happened.

The package: :mod:`.palette` (colours, splits), :mod:`.layout_sampling` (start layouts),
:mod:`.camera` (the top-down camera's geometry), :mod:`.scene`, :mod:`.suction`, :mod:`.base` (the
shared env), one module per task, and :mod:`.oracle` (a scripted expert). Importing it registers
both tasks with ManiSkill.
"""

from lgrl.explorllm.tabletop.base import LetterTabletopEnv
from lgrl.explorllm.tabletop.camera import CAMERA
from lgrl.explorllm.tabletop.letters_to_bowls import LettersToBowlsEnv
from lgrl.explorllm.tabletop.oracle import grasp_points, oracle_action
from lgrl.explorllm.tabletop.palette import (
    COLORS,
    HELDOUT_COLORS,
    LAYOUTS,
    SPLITS,
    TRAIN_COLORS,
)
from lgrl.explorllm.tabletop.place_letter_in_bowl import PlaceLetterInBowlEnv
from lgrl.explorllm.tabletop.suction import PICK, PLACE

__all__ = [
    "CAMERA",
    "COLORS",
    "HELDOUT_COLORS",
    "LAYOUTS",
    "PICK",
    "PLACE",
    "SPLITS",
    "TRAIN_COLORS",
    "LetterTabletopEnv",
    "LettersToBowlsEnv",
    "PlaceLetterInBowlEnv",
    "grasp_points",
    "oracle_action",
]
