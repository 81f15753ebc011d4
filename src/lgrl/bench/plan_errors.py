"""Plans with a known error, derived from any plan: what ``lgrl bench plan-errors`` trains on.

A plan's mistakes are of a few kinds, the ones real LLM answers make: a point named beside the
right one (a wrong keypoint or offset), an orientation turned about the approach axis, a release
at the wrong height. From a plan (shipped, a user's or an LLM's) this module derives plans with
one such error of a given size, each with one alternative per step (so the error, not the
affordance choice, is what the residual must correct):

- ``shift``: a step's target point (a transport's target, a pick's grasp point) displaced along
  world x, y or z, by each size of ``shifts`` (m);
- ``turn``: a transport that aligns axes turned about its approach axis by each of ``turns``
  (degrees): where the plan fixes an orientation, success can depend on it;
- ``release``: a PLACE transport that stops short of (or past) its target along the approach
  axis by each of ``releases`` (m): the object is let go at the wrong height.

The errors are found from each step's spec fields (``shift``, ``turn_degrees``, ``offset``) and
mode, for every step of any plan: no list of cases per task. A derived plan keeps its source's
provenance and says which error it carries.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from lgrl.errors import InvalidOptionError
from lgrl.planning.plan import Plan

ErrorKind = Literal["shift", "turn", "release"]
AXES = ("x", "y", "z")
#: The sizes of the issue's grid: 1, 2, 4 and 6 cm; 10, 20 and 30 degrees; 2 and 4 cm.
DEFAULT_SHIFTS = (0.01, 0.02, 0.04, 0.06)
DEFAULT_TURNS = (10.0, 20.0, 30.0)
DEFAULT_RELEASES = (0.02, 0.04)


@dataclass(frozen=True, order=True)
class PlanError:
    """One error: its kind, the plan step it is in (0-based), the axis and its size (m or deg)."""

    step: int
    kind: ErrorKind
    size: float
    axis: str = ""

    @property
    def name(self) -> str:
        """A file- and table-friendly name, e.g. ``s2-shift-x+0.04`` or ``s2-turn+10``."""
        axis = f"-{self.axis}" if self.axis else ""
        return f"s{self.step + 1}-{self.kind}{axis}{self.size:+g}"

    @property
    def magnitude(self) -> float:
        """The size the figure plots: cm for shifts and releases, degrees for turns."""
        return abs(self.size) * (1.0 if self.kind == "turn" else 100.0)

    def describe(self) -> str:
        unit = f"{self.size:+g} deg" if self.kind == "turn" else f"{self.size * 100:+g} cm"
        where = {"shift": f"along world {self.axis}", "turn": "about the approach axis"}
        return (
            f"step {self.step + 1} {self.kind} {where.get(self.kind, 'along the approach')} {unit}"
        )


def single_alternative(plan: Plan, choice: Mapping[int, int] | None = None) -> Plan:
    """``plan`` with one alternative per step: ``choice[j]`` for step j (default: the first)."""
    choice = dict(choice or {})
    steps = []
    for j, step in enumerate(plan.primitives):
        i = choice.get(j, 0)
        if not 0 <= i < len(step.alternatives):
            raise InvalidOptionError(
                f"step {j + 1} of the plan has {len(step.alternatives)} alternatives; "
                f"alternative {i} does not exist"
            )
        steps.append(step.model_copy(update={"alternatives": [step.alternatives[i]]}))
    return plan.model_copy(update={"primitives": steps})


def plan_errors(
    plan: Plan,
    shifts: Sequence[float] = DEFAULT_SHIFTS,
    turns: Sequence[float] = DEFAULT_TURNS,
    releases: Sequence[float] = DEFAULT_RELEASES,
) -> list[PlanError]:
    """Every error of the given sizes that the steps of ``plan`` can carry, in plan order."""
    found: list[PlanError] = []
    for j, step in enumerate(plan.primitives):
        spec = step.alternatives[0].spec
        fields = type(spec).model_fields
        if "shift" in fields:
            found += [PlanError(j, "shift", size, axis) for axis in AXES for size in shifts]
        if "turn_degrees" in fields and getattr(spec, "aligned_axes", None):
            found += [PlanError(j, "turn", size) for size in turns]
        if "offset" in fields and getattr(step, "mode", None) == "PLACE":
            found += [PlanError(j, "release", size) for size in releases]
    return found


def with_error(plan: Plan, error: PlanError) -> Plan:
    """``plan`` (one alternative per step) with ``error`` added to that step's spec; the result
    is validated again as a plan, so an error beyond a field's bounds is refused here."""
    steps = list(plan.primitives)
    step = steps[error.step]
    if len(step.alternatives) != 1:
        raise ValueError("derive errors from a single-alternative plan (single_alternative)")
    alternative = step.alternatives[0]
    spec = alternative.spec
    update: dict[str, Any]
    if error.kind == "shift":
        shift = list(getattr(spec, "shift", None) or (0.0, 0.0, 0.0))
        shift[AXES.index(error.axis)] += error.size
        update = {"shift": tuple(shift)}
    elif error.kind == "turn":
        update = {"turn_degrees": (getattr(spec, "turn_degrees", None) or 0.0) + error.size}
    else:
        update = {"offset": float(getattr(spec, "offset", 0.0)) + error.size}
    description = f"{alternative.description} [{error.describe()}]"
    new_alt = alternative.model_copy(
        update={"spec": spec.model_copy(update=update), "description": description[:300]}
    )
    steps[error.step] = step.model_copy(update={"alternatives": [new_alt]})
    provenance = plan.provenance.model_dump() | {"derived_error": error.describe()}
    data = plan.model_copy(update={"primitives": steps}).to_json_dict()
    data["provenance"] = provenance
    return Plan.model_validate(data)
