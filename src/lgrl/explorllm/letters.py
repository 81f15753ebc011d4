"""Letter shapes for the ExploRLLM tabletop: thin extruded letters made of box strokes.

A letter lives in its own *letter frame*: x to the reader's right, y up the letter, z out of the
table; the origin is the centre of the letter's bounding box at mid-thickness, so a letter lying flat
on the table has its origin at height ``LETTER_THICKNESS / 2``. Each stroke is one box of width
``STROKE_WIDTH`` drawn between two centre-line points (capped by half the width at both ends, so
strokes that meet leave no gap). Round letters (O, C) are rings of short chords.

The same stroke table drives both the simulator (``add_letter_to_builder``) and a batched torch test
of whether an xy point lies on a letter's solid footprint (``points_on_letters``), so tests and
diagnostics agree with the collision shapes by construction.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch

#: Width of every stroke, in metres (about 3 pixels of the 128 x 128 top-down camera, which sees
#: 0.6 m across).
STROKE_WIDTH = 0.014
#: Extrusion thickness of every letter, in metres.
LETTER_THICKNESS = 0.01
#: Outer height of the straight letters, in metres.
LETTER_HEIGHT = 0.07

_H = LETTER_HEIGHT / 2 - STROKE_WIDTH / 2  # centre-line half height
_W = 0.020  # centre-line half width of the straight letters
_RING = 0.026  # centre-line radius of O and C


@dataclass(frozen=True)
class Stroke:
    """One box of a letter, in the letter frame: centre, half extents and in-plane angle."""

    cx: float
    cy: float
    half_length: float  # along the stroke (the box's local x)
    half_width: float  # across the stroke (the box's local y)
    angle: float  # radians from the letter's x-axis to the stroke's direction


def segment(x0: float, y0: float, x1: float, y1: float, width: float = STROKE_WIDTH) -> Stroke:
    """A stroke of ``width`` along the centre line (x0, y0) -> (x1, y1), capped by width/2."""
    length = math.hypot(x1 - x0, y1 - y0)
    return Stroke(
        cx=(x0 + x1) / 2,
        cy=(y0 + y1) / 2,
        half_length=length / 2 + width / 2,
        half_width=width / 2,
        angle=math.atan2(y1 - y0, x1 - x0),
    )


def arc(radius: float, start: float, stop: float, chords: int) -> tuple[Stroke, ...]:
    """``chords`` straight strokes approximating the arc from angle ``start`` to ``stop``."""
    angles = [start + (stop - start) * i / chords for i in range(chords + 1)]
    points = [(radius * math.cos(a), radius * math.sin(a)) for a in angles]
    return tuple(segment(*points[i], *points[i + 1]) for i in range(chords))


def _a_crossbar() -> Stroke:
    y = -0.005
    x = _W - _W * (y + _H) / (2 * _H)  # where the right leg crosses height y
    return segment(-x, y, x, y)


#: Stroke tables of every letter, in the letter frame (metres).
LETTERS: dict[str, tuple[Stroke, ...]] = {
    "E": (
        segment(-_W, -_H, -_W, _H),
        segment(-_W, _H, _W, _H),
        segment(-_W, 0.0, 0.6 * _W, 0.0),
        segment(-_W, -_H, _W, -_H),
    ),
    "L": (segment(-_W, -_H, -_W, _H), segment(-_W, -_H, _W, -_H)),
    "O": arc(_RING, 0.0, 2 * math.pi, 12),
    "T": (segment(-1.2 * _W, _H, 1.2 * _W, _H), segment(0.0, _H, 0.0, -_H)),
    "U": (
        segment(-_W, _H, -_W, -_H),
        segment(-_W, -_H, _W, -_H),
        segment(_W, -_H, _W, _H),
    ),
    "V": (segment(-_W, _H, 0.0, -_H), segment(0.0, -_H, _W, _H)),
    # Held out: only the evaluation split uses these.
    "A": (segment(-_W, -_H, 0.0, _H), segment(0.0, _H, _W, -_H), _a_crossbar()),
    "C": arc(_RING, math.pi / 4, 7 * math.pi / 4, 9),
    "H": (segment(-_W, -_H, -_W, _H), segment(_W, -_H, _W, _H), segment(-_W, 0.0, _W, 0.0)),
    "Z": (segment(-_W, _H, _W, _H), segment(_W, _H, -_W, -_H), segment(-_W, -_H, _W, -_H)),
}

#: Letters seen in training (O and U have an empty centre: suction there fails).
TRAIN_LETTERS: tuple[str, ...] = ("E", "L", "O", "T", "U", "V")
#: Letters used only for evaluation (C also has an empty centre).
HELDOUT_LETTERS: tuple[str, ...] = ("A", "C", "H", "Z")


def stroke_corners(stroke: Stroke) -> list[tuple[float, float]]:
    """The four xy corners of a stroke's box, in the letter frame."""
    c, s = math.cos(stroke.angle), math.sin(stroke.angle)
    corners = []
    for du, dv in ((1, 1), (1, -1), (-1, -1), (-1, 1)):
        u, v = du * stroke.half_length, dv * stroke.half_width
        corners.append((stroke.cx + c * u - s * v, stroke.cy + s * u + c * v))
    return corners


def footprint_radius(letter: str) -> float:
    """Radius of the smallest origin-centred circle holding the letter's footprint (metres)."""
    return max(math.hypot(x, y) for st in LETTERS[letter] for x, y in stroke_corners(st))


def stroke_table(letters: Sequence[str]) -> tuple[torch.Tensor, torch.Tensor]:
    """Padded strokes of ``letters``: (L, S, 5) rows (cx, cy, half_length, half_width, angle) and
    an (L, S) validity mask, for the batched footprint test."""
    most = max(len(LETTERS[name]) for name in letters)
    table = torch.zeros((len(letters), most, 5))
    mask = torch.zeros((len(letters), most), dtype=torch.bool)
    for i, name in enumerate(letters):
        for j, st in enumerate(LETTERS[name]):
            table[i, j] = torch.tensor([st.cx, st.cy, st.half_length, st.half_width, st.angle])
            mask[i, j] = True
    return table, mask


def skeleton_table(letters: Sequence[str], spacing: float = 0.005) -> torch.Tensor:
    """Points along every stroke's centre line, at most ``spacing`` apart, padded (by repeating
    a letter's first point) to (L, P, 2). A point within ``d + STROKE_WIDTH / 2`` of the skeleton
    covers the letter's solid to within ``d``: a cheap proxy for overlap tests."""
    per_letter = []
    for name in letters:
        pts = []
        for st in LETTERS[name]:
            half = st.half_length - st.half_width  # the centre line, without the end caps
            n = max(1, math.ceil(2 * half / spacing))
            c, s = math.cos(st.angle), math.sin(st.angle)
            for i in range(n + 1):
                t = -half + 2 * half * i / n
                pts.append((st.cx + c * t, st.cy + s * t))
        per_letter.append(torch.tensor(pts))
    most = max(len(p) for p in per_letter)
    return torch.stack([torch.cat([p, p[:1].expand(most - len(p), 2)]) for p in per_letter])


def points_in_letter_frame(
    points: torch.Tensor, letter_xy: torch.Tensor, letter_yaw: torch.Tensor
) -> torch.Tensor:
    """World xy points (B, P, 2) expressed in the frames of letters at (B, 2) xy with (B,) yaw."""
    d = points - letter_xy[:, None, :]
    c, s = torch.cos(letter_yaw)[:, None], torch.sin(letter_yaw)[:, None]
    return torch.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], dim=-1)


def points_on_letters(
    points: torch.Tensor,
    strokes: torch.Tensor,
    mask: torch.Tensor,
    letter_xy: torch.Tensor | None = None,
    letter_yaw: torch.Tensor | None = None,
    margin: float = 0.0,
) -> torch.Tensor:
    """Whether each point lies on the letter's solid footprint (B, P) bool.

    ``points`` (B, P, 2) are in the letter frame, or in the world when the letter's xy (B, 2) and
    yaw (B,) are given (the letter assumed flat). ``strokes`` (B, S, 5) and ``mask`` (B, S) come from
    :func:`stroke_table` (indexed per batch row). ``margin`` grows (> 0) or shrinks (< 0) every
    stroke, e.g. by a suction cup's radius.
    """
    if letter_xy is not None:
        yaw = letter_yaw if letter_yaw is not None else torch.zeros_like(letter_xy[:, 0])
        points = points_in_letter_frame(points, letter_xy, yaw)
    d = points[:, :, None, :] - strokes[:, None, :, :2]  # (B, P, S, 2)
    c = torch.cos(strokes[:, None, :, 4])
    s = torch.sin(strokes[:, None, :, 4])
    u = c * d[..., 0] + s * d[..., 1]
    v = -s * d[..., 0] + c * d[..., 1]
    inside = (u.abs() <= strokes[:, None, :, 2] + margin) & (
        v.abs() <= strokes[:, None, :, 3] + margin
    )
    return (inside & mask[:, None, :]).any(dim=-1)


def add_letter_to_builder(
    builder: Any,
    letter: str,
    render_material: Any,
    physx_material: Any = None,
    density: float = 400.0,
    thickness: float = LETTER_THICKNESS,
) -> None:
    """Add one collision box and one visual box per stroke of ``letter`` to a SAPIEN/ManiSkill
    actor builder (``scene.create_actor_builder()``), in the letter frame described above."""
    import sapien  # local: keeps this module importable (and its footprint test usable) cheaply

    for st in LETTERS[letter]:
        q = [math.cos(st.angle / 2), 0.0, 0.0, math.sin(st.angle / 2)]
        pose = sapien.Pose(p=[st.cx, st.cy, 0.0], q=q)
        half = [st.half_length, st.half_width, thickness / 2]
        builder.add_box_collision(
            pose=pose, half_size=half, material=physx_material, density=density
        )
        builder.add_box_visual(pose=pose, half_size=half, material=render_material)
