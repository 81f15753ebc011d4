"""``lgrl bench plan-errors``: LLM-only and LGRL on plans with known errors (see
:mod:`lgrl.bench.plan_error_bench`)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, cast

from lgrl.cli._bench_runs import RUN_SETTINGS, add_run_options, execute, run_settings
from lgrl.planning.plan_sets import DEFAULT_PLAN_SET, PLAN_SETS

if TYPE_CHECKING:
    from lgrl.bench.plan_errors import ErrorKind

#: The options whose values make up a plan-errors benchmark (with only --out: the recorded ones).
SETTINGS = (
    *RUN_SETTINGS,
    "plan_set",
    "plan",
    "alternative",
    "kinds",
    "axes",
    "shifts",
    "turns",
    "releases",
    "in_steps",
)


def register(experiments: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``plan-errors`` experiment to ``lgrl bench``."""
    pe = experiments.add_parser(
        "plan-errors",
        help="LLM-only and LGRL on plans with a known error of a known size",
        description="From each task's plan (a shipped plan set's, or --plan TASK=FILE), keep one "
        "alternative per step (--alternative) and derive plans with one known error each: a "
        "step's target or grasp point shifted along world x, y or z (--shifts, metres), a "
        "transport that aligns axes turned about its approach axis (--turns, degrees), a PLACE "
        "released at the wrong height (--releases, metres). Each derived plan (and the "
        "unchanged one, 'exact') is written to DIR/plans/TASK/NAME.json and trained like a plan "
        "set of its own; DIR/plan_errors.png draws final success against error size, LLM-only "
        "beside LGRL. Re-running the same command resumes it, as for sample-efficiency.",
    )
    add_run_options(pe, "PickCube-v1 StackCube-v1", "llm-only lgrl-td3")
    pe.add_argument(
        "--plan-set",
        choices=PLAN_SETS,
        help=f"the shipped plans the errors are derived from (default: {DEFAULT_PLAN_SET})",
    )
    pe.add_argument(
        "--plan",
        nargs="+",
        action="extend",
        metavar="TASK=FILE",
        help="derive TASK's errors from this plan file instead (a user's or an LLM's plan)",
    )
    pe.add_argument(
        "--alternative",
        nargs="+",
        action="extend",
        metavar="[TASK:]J:I",
        help="keep alternative I of step J (from 0; default 0 for every step); without TASK, "
        "for every task",
    )
    pe.add_argument(
        "--kinds",
        nargs="+",
        choices=("shift", "turn", "release"),
        help="which errors to derive (default: all three)",
    )
    pe.add_argument(
        "--axes", nargs="+", choices=("x", "y", "z"), help="world axes of a shift (default: all)"
    )
    pe.add_argument(
        "--shifts", nargs="+", type=float, metavar="M", help="default: 0.01 0.02 0.04 0.06"
    )
    pe.add_argument("--turns", nargs="+", type=float, metavar="DEG", help="default: 10 20 30")
    pe.add_argument("--releases", nargs="+", type=float, metavar="M", help="default: 0.02 0.04")
    pe.add_argument(
        "--in-steps",
        nargs="+",
        type=int,
        metavar="J",
        help="plan steps (from 1) whose alternatives get the errors (default: every step)",
    )
    pe.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lgrl.bench.executor_options import make_executor
    from lgrl.bench.layout import BenchDir
    from lgrl.bench.plan_error_bench import (
        DEFAULT_METHODS,
        ErrorGrid,
        parse_choice,
        plan_error_spec,
        write_plans,
    )
    from lgrl.bench.plan_errors import DEFAULT_RELEASES, DEFAULT_SHIFTS, DEFAULT_TURNS
    from lgrl.bench.spec import (
        DEFAULT_TASKS,
        build_spec,
        check_recorded,
        load_recorded,
        record_or_check,
    )

    bench = BenchDir(args.out)
    if all(getattr(args, name) is None for name in SETTINGS):
        spec = load_recorded(bench)
    else:
        tasks = list(dict.fromkeys(args.tasks or DEFAULT_TASKS))
        files = _pairs(args.plan or [], tasks)
        grid = ErrorGrid(
            kinds=cast("tuple[ErrorKind, ...]", tuple(args.kinds or ("shift", "turn", "release"))),
            axes=tuple(args.axes or ("x", "y", "z")),
            shifts=tuple(args.shifts or DEFAULT_SHIFTS),
            turns=tuple(args.turns or DEFAULT_TURNS),
            releases=tuple(args.releases or DEFAULT_RELEASES),
            in_steps=tuple(args.in_steps) if args.in_steps else None,
        )
        plan_set = args.plan_set or DEFAULT_PLAN_SET
        settings = run_settings(args) | {"methods": args.methods or list(DEFAULT_METHODS)}
        base = build_spec(**settings, plan_sets=(plan_set,))
        choices = parse_choice(args.alternative or [], tasks)
        spec, plans = plan_error_spec(base, plan_set, files, choices, grid)
        if args.report_only:
            check_recorded(bench, spec)
        else:
            record_or_check(bench, spec)
            write_plans(bench, plans)
    executor = None if args.report_only else make_executor(args, spec.backend == "gpu")
    return execute(args, spec, bench, executor, plot=bench.root / "plan_errors.png")


def _pairs(items: list[str], tasks: list[str]) -> dict[str, str]:
    """``TASK=FILE`` items -> {task: file}, for tasks of the benchmark only."""
    from lgrl.errors import InvalidOptionError

    out: dict[str, str] = {}
    for item in items:
        task, sep, file = item.partition("=")
        if not sep or not file:
            raise InvalidOptionError(f"--plan takes TASK=FILE, got {item!r}")
        if task not in tasks:
            raise InvalidOptionError(f"--plan names {task!r}, which is not in --tasks")
        out[task] = file
    return out
