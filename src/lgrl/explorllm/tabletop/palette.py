"""Colours, letter/colour splits and layouts of the tabletop: plain data, no simulator import."""

from __future__ import annotations

from lgrl.explorllm.letters import HELDOUT_LETTERS, TRAIN_LETTERS

#: RGB of every colour a letter or bowl can take.
COLORS: dict[str, tuple[float, float, float]] = {
    "red": (0.85, 0.10, 0.10),
    "green": (0.10, 0.65, 0.20),
    "blue": (0.15, 0.30, 0.90),
    "yellow": (0.95, 0.85, 0.10),
    "cyan": (0.10, 0.80, 0.85),
    # Held out:
    "orange": (1.00, 0.50, 0.00),
    "purple": (0.55, 0.15, 0.75),
    "pink": (1.00, 0.45, 0.70),
    "white": (0.95, 0.95, 0.95),
}
TRAIN_COLORS: tuple[str, ...] = ("red", "green", "blue", "yellow", "cyan")
HELDOUT_COLORS: tuple[str, ...] = ("orange", "purple", "pink", "white")
#: The ExploRLLM paper's generalisation split (Sec. V): letters and colours seen in training, and
#: others kept for evaluation only.
SPLITS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "train": (TRAIN_LETTERS, TRAIN_COLORS),
    "heldout": (HELDOUT_LETTERS, HELDOUT_COLORS),
}
#: NO: no object overlaps another; AO: letters lie against and on each other (the paper's two
#: layouts).
LAYOUTS = ("NO", "AO")
TABLE_COLOR = (0.42, 0.36, 0.30)
