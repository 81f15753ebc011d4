"""``lgrl bench``: the paper's comparison experiments; today ``sample-efficiency`` (Fig. 3(a))."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from lgrl.bench.executor_options import make_executor
from lgrl.cli import _bench_plan_errors
from lgrl.cli._args import (
    output_file_ending,
    positive_float_at_most,
)
from lgrl.cli._bench_runs import RUN_SETTINGS, add_run_options, execute, run_settings
from lgrl.cli.main import METHOD_NAMES
from lgrl.planning.plan_sets import DEFAULT_PLAN_SET, PLAN_SETS
from lgrl.train.bounds import MOST_RATIOS

if TYPE_CHECKING:
    from lgrl.bench.executors import LocalExecutor, RayExecutor
    from lgrl.bench.spec import BenchSpec

#: The options that make up a benchmark's settings (compared with DIR/bench.json).
SETTINGS = (*RUN_SETTINGS, "utd", "plan_sets")


def register(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], common: argparse.ArgumentParser
) -> None:
    p = sub.add_parser(
        "bench",
        parents=[common],
        help="run a comparison experiment (sample efficiency, Fig. 3(a); plan errors)",
        description="Comparison experiments: every (task, method, seed) trains into its own run "
        "directory under --out with the same trainer as 'lgrl train'; an interrupted benchmark "
        "continues when the same command is run again, and the report (CSV, Markdown table, "
        "figure) is regenerated from the run directories.",
        epilog=METHOD_NAMES,
    )
    experiments = p.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)
    se = experiments.add_parser(
        "sample-efficiency",
        help="success vs env steps per method and task (Fig. 3(a))",
        description="Train each method on each task and plan set for --steps env steps with "
        "each of --seeds, one after another in this process, into "
        "DIR/runs/TASK/PLANSET/METHOD/sSEED, then write DIR/curves.csv (task, plan set, method, "
        "seed, step, success_rate), DIR/table.md (success at 25/50/75/100% of the steps with "
        "95% intervals, the best, env steps to reach 0.2/0.5/0.8, LLM-only, env steps/s) and "
        "DIR/sample_efficiency.png (a panel per task and plan set, mean with a 95% band, "
        "LLM-only dashed). Methods: llm-only (not trained: the base policy's success every run "
        "measures), lgrl-ALGO, ALGO-sparse, ALGO-dense, text2reward-ALGO with ALGO td3, ppo or "
        "sac, and rlpd-N (RLPD, i.e. SAC with 10 LayerNorm critics and half-demo batches, on N "
        "motion-planned demonstrations made once per task into DIR/demos/). Re-running the "
        "same command skips finished runs and resumes checkpointed ones; the same command in a "
        "second shell trains another run at the same time (each run is claimed by the process "
        "training it); other settings on an existing DIR are refused. With only --out, DIR's "
        "recorded settings are used.",
    )
    add_run_options(
        se,
        "PickCube-v1 StackCube-v1",
        "llm-only lgrl-td3 td3-sparse td3-dense text2reward-td3 rlpd-10 rlpd-100",
    )
    se.add_argument(
        "--plan-sets",
        nargs="+",
        choices=PLAN_SETS,
        metavar="SET",
        help="shipped plan sets to run every method with: reference, gpt4o (default: reference)",
    )
    se.add_argument(
        "--utd",
        type=positive_float_at_most(MOST_RATIOS["utd_ratio"]),
        metavar="X",
        help="RLPD's update-to-data ratio (default: 4, lgrl.train.methods.RLPD_UTD; the paper's "
        "is 20); the other methods keep their learner's own (1)",
    )
    se.set_defaults(func=run_sample_efficiency)
    _bench_plan_errors.register(experiments)
    report = experiments.add_parser(
        "report",
        help="print the table of a benchmark folder or of recorded rows",
        description="Print, per task, plan set and method: the seeds, success at 25/50/75/100% "
        "of the budget (mean over seeds with its 95% t-interval), the best success reached, the "
        "env steps to reach 0.2, 0.5 and 0.8, LLM-only and env steps/s. DIR is a benchmark "
        "folder (with bench.json) or a folder of rows ('sample-efficiency --record'). Rows made "
        "by other library code than this checkout's are marked.",
    )
    report.add_argument("dir", metavar="DIR")
    report.add_argument("--json", action="store_true", help="one JSON list of the table's rows")
    report.add_argument(
        "--plot",
        type=output_file_ending(".png"),
        metavar="FILE",
        help="also draw the figure into FILE (.png): a panel per task and plan set with 95%% "
        "bands, or for plan-errors rows success against error size",
    )
    report.set_defaults(func=run_report)


def run_sample_efficiency(args: argparse.Namespace) -> int:
    from lgrl.bench.layout import BenchDir
    from lgrl.bench.spec import build_spec, check_recorded, load_recorded, record_or_check

    bench = BenchDir(args.out)
    spec: BenchSpec
    executor: LocalExecutor | RayExecutor | None = None
    if all(getattr(args, name) is None for name in SETTINGS):
        spec = load_recorded(bench)  # continue (or report) with the recorded settings
        if not args.report_only:
            executor = make_executor(args, spec.backend == "gpu")
    else:
        spec = build_spec(
            **run_settings(args),
            rlpd_utd=args.utd,
            plan_sets=args.plan_sets or [DEFAULT_PLAN_SET],
        )
        if args.report_only:
            check_recorded(bench, spec)
        else:
            executor = make_executor(args, spec.backend == "gpu")
            record_or_check(bench, spec)
    return execute(args, spec, bench, executor)


def run_report(args: argparse.Namespace) -> int:
    import json

    from lgrl.bench.report import load_records, report_rows
    from lgrl.bench.results import groups, table_markdown
    from lgrl.errors import InvalidOptionError

    folder = Path(args.dir)
    if (folder / "config.json").is_file() and not (folder / "bench.json").exists():
        raise InvalidOptionError(
            f"{folder} is a training run, not a benchmark or a folder of rows: its curve is in "
            f"{folder / 'plots'}, and `lgrl eval TASK --policy {folder}` evaluates it"
        )
    records = load_records(folder)
    if not records and not args.json:
        # Not an error: a benchmark that has just started has no finished run yet.
        print(
            f"lgrl bench report: no finished runs in {args.dir} yet (a run counts once it has "
            "finished; rows come from 'sample-efficiency --record DIR')",
            file=sys.stderr,
        )
        return 0
    from lgrl.bench.plan_error_plot import TABLE_TITLE, plan_error_records, plot_plan_errors

    rows = report_rows(records)
    plan_errors = plan_error_records(records)
    if args.plot and plan_errors:
        plot_plan_errors(records, Path(args.plot))
    elif args.plot:
        from lgrl.bench.plot import plot_sample_efficiency

        plot_sample_efficiency(records, Path(args.plot), list(groups(records)))
    if args.json:
        print(json.dumps(rows, indent=1))
    elif plan_errors:
        print(table_markdown(rows, title=TABLE_TITLE), end="")
    else:
        print(table_markdown(rows), end="")
    return 0
