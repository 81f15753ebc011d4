"""``lgrl bench plan-errors``: LLM-only and LGRL on plans with a known error of a known size.

For each task, a plan (a shipped plan set's, or a file) is cut to one alternative per step
(:func:`lgrl.bench.plan_errors.single_alternative`), and every error it can carry
(:func:`lgrl.bench.plan_errors.plan_errors`) is written as a plan of the benchmark's own into
``DIR/plans/TASK/NAME.json``, beside the unchanged plan (``exact``). Each such plan is a plan set
of its task in an ordinary benchmark (:class:`lgrl.bench.spec.BenchSpec` with ``plans``), so runs,
claims, resumes, recorded rows and ``lgrl bench report`` work as for the sample-efficiency
benchmark; the figure is success against error size (:mod:`lgrl.bench.plan_error_plot`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path

from lgrl.bench.layout import BenchDir
from lgrl.bench.plan_errors import (
    DEFAULT_RELEASES,
    DEFAULT_SHIFTS,
    DEFAULT_TURNS,
    ErrorKind,
    PlanError,
    plan_errors,
    single_alternative,
    with_error,
)
from lgrl.bench.spec import BenchSpec
from lgrl.errors import InvalidOptionError
from lgrl.fileio import atomic_write_text
from lgrl.planning.plan import Plan
from lgrl.planning.store import load_plan, plan_source, plan_to_json

PLAN_ERRORS = "plan-errors"
#: The plan set name of the unchanged single-alternative plan (error size 0).
EXACT = "exact"
#: The methods compared: the base policy alone and LGRL's residual over it.
DEFAULT_METHODS = ("llm-only", "lgrl-td3")
KINDS: tuple[ErrorKind, ...] = ("shift", "turn", "release")


@dataclasses.dataclass(frozen=True)
class ErrorGrid:
    """Which errors to derive: their kinds, the world axes of a shift, and the sizes."""

    kinds: Sequence[ErrorKind] = KINDS
    axes: Sequence[str] = ("x", "y", "z")
    shifts: Sequence[float] = DEFAULT_SHIFTS
    turns: Sequence[float] = DEFAULT_TURNS
    releases: Sequence[float] = DEFAULT_RELEASES
    #: Plan steps (counted from 1, as the names' ``s2``) that carry errors; None: every step.
    in_steps: Sequence[int] | None = None

    def select(self, plan: Plan) -> list[PlanError]:
        found = plan_errors(plan, self.shifts, self.turns, self.releases)
        return [
            e
            for e in found
            if e.kind in self.kinds
            and (not e.axis or e.axis in self.axes)
            and (self.in_steps is None or e.step + 1 in self.in_steps)
        ]


def source_plan(task: str, plan_set: str, plan_file: str | None) -> Plan:
    """The plan the errors are derived from: ``plan_file``, else the task's in ``plan_set``."""
    return load_plan(plan_source(task, plan_file, plan_set), expected_task=task)


def derived_plans(
    plan: Plan, grid: ErrorGrid, choice: Mapping[int, int] | None = None
) -> dict[str, Plan]:
    """``exact`` (``plan`` with one alternative per step) and every error of ``grid`` on it."""
    exact = single_alternative(plan, choice)
    plans = {EXACT: exact}
    for error in grid.select(exact):
        plans[error.name] = with_error(exact, error)
    return plans


def plan_path(task: str, name: str) -> str:
    """Where a derived plan lives, relative to the benchmark folder."""
    return (Path("plans") / task / f"{name}.json").as_posix()


def write_plans(bench: BenchDir, plans: Mapping[str, Mapping[str, Plan]]) -> None:
    """Write every task's derived plans to ``DIR/plans/TASK/NAME.json`` (atomically; a file
    already holding the same plan is left alone). Called once ``bench.json`` is recorded, so
    a folder is a benchmark before any plan goes into it."""
    for task, named in plans.items():
        for name, plan in named.items():
            path = bench.root / plan_path(task, name)
            text = plan_to_json(plan)
            if not path.is_file() or path.read_text(encoding="utf-8") != text:
                atomic_write_text(path, text)


def plan_error_spec(
    base: BenchSpec,
    plan_set: str,
    plan_files: Mapping[str, str],
    choices: Mapping[str, Mapping[int, int]],
    grid: ErrorGrid,
) -> tuple[BenchSpec, dict[str, dict[str, Plan]]]:
    """The benchmark's settings (``base``'s tasks, methods, budgets and schedule, built by
    :func:`lgrl.bench.spec.build_spec` with ``plan_sets=(plan_set,)``) with every task's derived
    plans as plan sets of its own, and those plans (name -> plan), to be written with
    :func:`write_plans` once the settings are recorded."""
    for task in plan_files:
        if task not in base.tasks:
            raise InvalidOptionError(f"--plan names {task!r}, which is not in --tasks")
    if any(not m.uses_plan for m in base.trained_methods):
        raise InvalidOptionError(
            "plan-errors compares methods that run the plan (llm-only, lgrl-ALGO); a baseline "
            "without a plan is the same run for every error: use sample-efficiency for it"
        )
    derived = {
        task: derived_plans(
            source_plan(task, plan_set, plan_files.get(task)), grid, choices.get(task)
        )
        for task in base.tasks
    }
    names = {
        task: {name: plan_path(task, name) for name in named} for task, named in derived.items()
    }
    spec = dataclasses.replace(base, plan_sets=[], plans=names, experiment=PLAN_ERRORS)
    return spec, derived


def parse_choice(items: Sequence[str], tasks: Sequence[str]) -> dict[str, dict[int, int]]:
    """``[TASK:]J:I`` items (step J keeps its alternative I, both counted from 0 as ``lgrl eval
    --alternative`` counts them) -> {task: {step: alternative}}; without TASK, every task."""
    out: dict[str, dict[int, int]] = {}
    for item in items:
        parts = item.split(":")
        if len(parts) not in (2, 3) or not all(p.strip().isdigit() for p in parts[-2:]):
            raise InvalidOptionError(f"--alternative takes [TASK:]J:I, got {item!r}")
        named = [parts[0]] if len(parts) == 3 else list(tasks)
        for task in named:
            if task not in tasks:
                raise InvalidOptionError(f"--alternative names {task!r}, not in --tasks")
            out.setdefault(task, {})[int(parts[-2])] = int(parts[-1])
    return out
