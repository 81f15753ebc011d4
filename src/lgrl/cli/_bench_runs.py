"""What every ``lgrl bench`` experiment that trains runs shares: its options and its run loop
(train the unfinished runs, then write and print the report)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lgrl.bench.executor_options import add_executor_options
from lgrl.cli._args import output_dir, positive_int, seed
from lgrl.cli.main import METHOD_NAMES, subcommand_task_module_option

if TYPE_CHECKING:
    from lgrl.bench.executors import LocalExecutor, RayExecutor
    from lgrl.bench.layout import BenchDir
    from lgrl.bench.spec import BenchSpec


#: The options of :func:`add_run_options` that are a benchmark's settings (compared with
#: DIR/bench.json; with none of them given, a benchmark goes on with its recorded ones).
RUN_SETTINGS = (
    "tasks",
    "methods",
    "steps",
    "steps_per_task",
    "seeds",
    "eval_every",
    "eval_episodes",
    "final_eval_episodes",
    "num_envs",
    "episode_steps",
    "backend",
)


def run_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The options of :func:`add_run_options` as :func:`lgrl.bench.spec.build_spec`'s keywords,
    with their defaults filled in."""
    return {
        "tasks": args.tasks,
        "methods": args.methods,
        "steps": args.steps,
        "steps_per_task": args.steps_per_task or (),
        "seeds": [0] if args.seeds is None else args.seeds,
        "eval_every": args.eval_every,
        "eval_episodes": 20 if args.eval_episodes is None else args.eval_episodes,
        "final_eval_episodes": 50 if args.final_eval_episodes is None else args.final_eval_episodes,
        "num_envs": 2 if args.num_envs is None else args.num_envs,
        "episode_steps": args.episode_steps or (),
        "backend": args.backend or "cpu",
    }


def add_run_options(se: argparse.ArgumentParser, default_tasks: str, default_methods: str) -> None:
    """The options of every benchmark that trains runs: what it runs, its budgets and
    schedule, where it goes, and how the runs execute."""
    se.epilog = METHOD_NAMES
    subcommand_task_module_option(se)
    se.add_argument("--tasks", nargs="+", metavar="TASK", help=f"default: {default_tasks}")
    se.add_argument("--methods", nargs="+", metavar="METHOD", help=f"default: {default_methods}")
    se.add_argument("--steps", type=int, metavar="N", help="env steps per run (required to start)")
    se.add_argument(
        "--steps-per-task",
        nargs="+",
        action="extend",
        metavar="TASK=N",
        help="env steps per run of TASK instead of --steps; repeatable",
    )
    se.add_argument(
        "--seeds", type=seed, nargs="+", metavar="N", help="seeds of every method (default: 0)"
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
        metavar="N",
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
    se.add_argument("--num-envs", type=int, metavar="N", help="parallel envs per run (default: 2)")
    se.add_argument(
        "--learner-threads",
        type=positive_int,
        default=1,
        metavar="N",
        help="torch threads of each run's learner (default: 1, one run per core); how the runs "
        "are executed, not a setting of the benchmark: a resumed run takes the number given now",
    )
    se.add_argument(
        "--report-only",
        action="store_true",
        help="train nothing: regenerate curves.csv, table.md and the figure from DIR's runs",
    )


def execute(
    args: argparse.Namespace,
    spec: BenchSpec,
    bench: BenchDir,
    executor: LocalExecutor | RayExecutor | None,
    plot: Path | None = None,
) -> int:
    """Train every unfinished run of a recorded benchmark on ``executor`` (None: report only),
    then regenerate and print its report (``plot``: where its figure is, default the
    sample-efficiency one)."""
    from lgrl.bench.report import write_report
    from lgrl.bench.runner import run_bench
    from lgrl.train.stopping import RunStopped

    if executor is not None:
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
    print(f"finished runs: {len(records)}; curves: {bench.curves}; plot: {plot or bench.plot}")
    return 0
