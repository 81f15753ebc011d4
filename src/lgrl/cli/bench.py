"""``lgrl bench``: the paper's comparison experiments; today ``sample-efficiency`` (Fig. 3(a))."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lgrl.bench.executor_options import add_executor_options, make_executor
from lgrl.cli._args import (
    output_dir,
    output_file_ending,
    positive_float_at_most,
    positive_int,
    seed,
)
from lgrl.cli.main import subcommand_task_module_option
from lgrl.planning.plan_sets import DEFAULT_PLAN_SET, PLAN_SETS
from lgrl.train.bounds import MOST_RATIOS

#: The options that make up a benchmark's settings (compared with DIR/bench.json).
SETTINGS = (
    "tasks",
    "methods",
    "steps",
    "steps_per_task",
    "seeds",
    "eval_every",
    "eval_episodes",
    "final_eval_episodes",
    "utd",
    "num_envs",
    "plan_sets",
    "episode_steps",
    "backend",
)


def register(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], common: argparse.ArgumentParser
) -> None:
    p = sub.add_parser(
        "bench",
        parents=[common],
        help="run a comparison experiment of the paper (sample efficiency, Fig. 3(a))",
        description="Comparison experiments: every (task, method, seed) trains into its own run "
        "directory under --out with the same trainer as 'lgrl train'; an interrupted benchmark "
        "continues when the same command is run again, and the report (CSV, Markdown table, "
        "figure) is regenerated from the run directories.",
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
    subcommand_task_module_option(se)
    se.add_argument("--tasks", nargs="+", metavar="TASK", help="default: PickCube-v1 StackCube-v1")
    se.add_argument(
        "--methods",
        nargs="+",
        metavar="METHOD",
        help="default: llm-only lgrl-td3 td3-sparse td3-dense text2reward-td3 rlpd-10 rlpd-100",
    )
    se.add_argument("--steps", type=int, metavar="N", help="env steps per run (required to start)")
    se.add_argument(
        "--steps-per-task",
        nargs="+",
        action="extend",
        metavar="TASK=N",
        help="env steps per run of TASK instead of --steps; repeatable",
    )
    se.add_argument(
        "--seeds", type=seed, nargs="+", metavar="S", help="seeds of every method (default: 0)"
    )
    se.add_argument(
        "--plan-sets",
        nargs="+",
        choices=PLAN_SETS,
        metavar="SET",
        help="shipped plan sets to run every method with: reference, gpt4o (default: reference)",
    )
    se.add_argument(
        "--episode-steps",
        nargs="+",
        action="extend",
        metavar="TASK=N",
        help="control steps per episode of TASK for every method, training and evaluation "
        "(default: the task profile's); RLPD learns from the demos that fit",
    )
    se.add_argument(
        "--backend",
        choices=("cpu", "gpu"),
        help="simulator backend of every run (default: cpu; gpu: ManiSkill's GPU simulation, "
        "--num-envs envs in one process)",
    )
    se.add_argument(
        "--record",
        type=output_dir,
        metavar="ROWS",
        help="also record every finished run as a row under ROWS (e.g. benchmarks/results/fig3), "
        "with the commit that made it; 'lgrl bench report ROWS' rebuilds the table from them",
    )
    se.add_argument(
        "--out", type=output_dir, required=True, metavar="DIR", help="the benchmark folder"
    )
    add_executor_options(se)
    se.add_argument(
        "--eval-every",
        type=int,
        metavar="E",
        help="env steps between evaluations (default: a tenth of the task's steps)",
    )
    se.add_argument(
        "--eval-episodes", type=int, metavar="N", help="episodes per evaluation (default: 20)"
    )
    se.add_argument(
        "--final-eval-episodes",
        type=int,
        metavar="N",
        help="episodes of a run's final evaluation and of its LLM-only figure (default: 50)",
    )
    se.add_argument(
        "--utd",
        type=positive_float_at_most(MOST_RATIOS["utd_ratio"]),
        metavar="U",
        help="RLPD's update-to-data ratio (default: 4, lgrl.train.methods.RLPD_UTD; the paper's "
        "is 20); the other methods keep their learner's own (1)",
    )
    se.add_argument("--num-envs", type=int, metavar="N", help="parallel envs per run (default: 2)")
    se.add_argument(
        "--learner-threads",
        type=positive_int,
        default=1,
        metavar="T",
        help="torch threads of each run's learner (default 1: one run per core); how the runs "
        "are executed, not a setting of the benchmark: a resumed run takes the number given now",
    )
    se.add_argument(
        "--report-only",
        action="store_true",
        help="train nothing: regenerate curves.csv, table.md and the figure from DIR's runs",
    )
    se.set_defaults(func=run_sample_efficiency)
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
        help="also draw the figure (a panel per task and plan set, 95%% bands) into FILE (.png)",
    )
    report.set_defaults(func=run_report)


def run_sample_efficiency(args: argparse.Namespace) -> int:
    from lgrl.bench.layout import BenchDir
    from lgrl.bench.report import write_report
    from lgrl.bench.runner import run_bench
    from lgrl.bench.spec import (
        BenchSpec,
        build_spec,
        check_recorded,
        load_recorded,
        record_or_check,
    )
    from lgrl.train.stopping import RunStopped

    bench = BenchDir(args.out)
    spec: BenchSpec
    if all(getattr(args, name) is None for name in SETTINGS):
        spec = load_recorded(bench)  # continue (or report) with the recorded settings
        if not args.report_only:
            executor = make_executor(args, spec.backend == "gpu")
    else:
        spec = build_spec(
            tasks=args.tasks,
            methods=args.methods,
            steps=args.steps,
            steps_per_task=args.steps_per_task or (),
            seeds=[0] if args.seeds is None else args.seeds,
            eval_every=args.eval_every,
            eval_episodes=20 if args.eval_episodes is None else args.eval_episodes,
            final_eval_episodes=50
            if args.final_eval_episodes is None
            else args.final_eval_episodes,
            rlpd_utd=args.utd,
            num_envs=2 if args.num_envs is None else args.num_envs,
            plan_sets=args.plan_sets or [DEFAULT_PLAN_SET],
            episode_steps=args.episode_steps or (),
            backend=args.backend or "cpu",
        )
        if args.report_only:
            check_recorded(bench, spec)
        else:
            executor = make_executor(args, spec.backend == "gpu")
            record_or_check(bench, spec)
    if not args.report_only:
        task_modules = [
            str(Path(m).resolve()) if m.endswith(".py") else m for m in args.task_module
        ]
        rows = Path(args.record) if args.record else None
        try:
            counts = run_bench(
                spec,
                bench,
                task_modules,
                after_run=lambda: write_report(spec, bench, rows),
                executor=executor,
                learner_threads=args.learner_threads,
            )
        except RunStopped as stopped:  # a benchmark resumes its unfinished runs itself
            raise stopped.going_on_with(
                "run the same lgrl bench command again; it resumes this run from there"
            ) from None
        print(
            f"{sum(counts.values())} runs: {counts['done']} already finished, "
            f"{counts['resume']} resumed, {counts['start']} started"
            + (f", {counts['busy']} left to other processes" if counts["busy"] else "")
        )
    records = write_report(spec, bench, Path(args.record) if args.record else None)
    print(bench.table.read_text(encoding="utf-8"), end="")
    print(f"finished runs: {len(records)}; curves: {bench.curves}; plot: {bench.plot}")
    return 0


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
    rows = report_rows(records)
    if args.plot:
        from lgrl.bench.plot import plot_sample_efficiency

        plot_sample_efficiency(records, Path(args.plot), list(groups(records)))
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        print(table_markdown(rows), end="")
    return 0
