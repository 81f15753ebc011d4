"""The ExploRLLM paper's Tables I and II on lgrl's tabletop: train every row, print one table.

    .venv/bin/python benchmarks/explorllm_table.py                 # Table I (many hours on 2 cores)
    .venv/bin/python benchmarks/explorllm_table.py --table 2       # Table II: epsilon sweep, SH-NO
    .venv/bin/python benchmarks/explorllm_table.py --scale 0.001 --eval-every 50000 --eval-episodes 2 --candidate-episodes 1  # smoke

Table II (``--table 2``): success and training return (mean over the run's evaluation
intervals, and over the last one) for each epsilon on SH-NO. Table I columns: short horizon
(PlaceLetterInBowl) NO and AO at 25k steps after the 20k warm-up, long horizon (LettersToBowls)
NO at 75k; rows ExploRLLM (epsilon 0.2), plain SAC (epsilon 0; not at LH, as in the paper) and
the code policy alone (evaluated, not trained), open loop as a Code-as-Policies program runs (one
pick and one place per move) and closed loop (retrying within the step limit). Each cell is
success over 50 evaluation episodes and the low-level error rate; the held-out split and wall
time are printed beside. Runs live under ``--runs``: a finished one (result.json) is read back, so the script can
be stopped and started again (an unfinished one starts over, as its crops buffer is not saved,
unless ``--resume-unfinished``). The same command in a second shell trains other rows at the same
time (each run is claimed with ``lgrl.bench.claim``); either prints the table once every row is
finished. ``--executor ray [--address HOST:PORT]`` trains every row as a Ray Tune trial on a
cluster, through the executors of ``lgrl bench`` (docs/cluster.md). A row recorded in
``benchmarks/results/explorllm/`` with the same config is read from there (``--retrain`` trains
it again), so the table can be finished over several sessions. One seed; figures on a shared
2-core machine are noisy.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lgrl.bench.claim import claim
from lgrl.bench.executor_options import add_executor_options, make_executor
from lgrl.errors import LgrlError
from lgrl.explorllm.jobs import row_job
from lgrl.explorllm.train import ExplorllmConfig, config_from_dict, evaluate_policy
from lgrl.provenance import code_tree
from lgrl.train.rundir import RunDir

if TYPE_CHECKING:
    from lgrl.bench.executors import LocalExecutor, RayExecutor

COLUMNS = {
    "SH-NO": ("PlaceLetterInBowl-v1", "NO", 25_000),
    "SH-AO": ("PlaceLetterInBowl-v1", "AO", 25_000),
    "LH-NO": ("LettersToBowls-v1", "NO", 75_000),
}
TABLE_1_EPSILONS = (0.2, 0.0)
#: Cells the paper leaves empty ("–"): it has no plain-SAC long-horizon run, so neither does the
#: table (95k steps, about two hours on one core). ``lgrl train`` still trains it.
NOT_IN_PAPER = {("LH-NO", 0.0)}
TABLE_2_EPSILONS = (0.0, 0.2, 0.5, 0.9)
#: The code policy alone (evaluated, not trained), as ``lgrl eval --policy`` names it.
CODE_ROWS = {
    "cap": "code policy alone, open loop (CaP-style)",
    "code": "code policy alone, closed loop",
}


#: Finished rows kept in the repository (config, metrics, result, plot; no checkpoints), so that a
#: table can be completed over several sessions; see its README for the commit of each row.
RECORDED = Path(__file__).parent / "results" / "explorllm"


def recorded_result(
    cfg: ExplorllmConfig, name: str, recorded: Path | None, accept_older: bool = False
) -> dict[str, Any] | None:
    """The recorded result of row ``name`` if one was trained with ``cfg`` by this checkout's
    library code (``src/lgrl`` at the row's ``commit``, :func:`lgrl.provenance.code_tree`). A
    field added to the config after the row was recorded counts as its default, so a new option
    does not force every recorded row to be trained again. A row from other library code is
    refused (trained again) unless ``accept_older``; then it says so in ``older_code``."""
    if recorded is None or not (recorded / name / "result.json").exists():
        return None
    try:
        kept_cfg = config_from_dict(json.loads((recorded / name / "config.json").read_text()))
    except TypeError:  # a field this code no longer has
        return None
    if kept_cfg != cfg:
        return None
    result: dict[str, Any] = json.loads((recorded / name / "result.json").read_text())
    commit = result.get("commit")
    if commit is None or code_tree(commit) != code_tree():
        if not accept_older:
            return None
        result["older_code"] = commit or "unknown"
    result["recorded"] = str(recorded / name)
    return result


@dataclass(frozen=True)
class Row:
    """One row to produce: its config, and whether a recorded copy may stand in for it."""

    cfg: ExplorllmConfig
    may_read_recorded: bool = True


def rows_to_train_first(
    rows: dict[Path, ExplorllmConfig], retrain: list[str] | None, seed: int
) -> dict[Path, Row]:
    """``rows`` with the ones named by ``--retrain`` (all when it names none) marked to be trained
    again and moved to the front, in the order named. An unknown name is refused in one line."""
    if retrain is None:
        return {out: Row(cfg) for out, cfg in rows.items()}
    if not retrain:
        return {out: Row(cfg, may_read_recorded=False) for out, cfg in rows.items()}
    by_name = {out.name.removesuffix(f"-s{seed}"): out for out in rows}
    unknown = [name for name in retrain if name not in by_name]
    if unknown:
        raise SystemExit(
            f"--retrain: no row {', '.join(unknown)} in this table; its rows are "
            f"{', '.join(by_name)}"
        )
    first = {by_name[name]: Row(rows[by_name[name]], may_read_recorded=False) for name in retrain}
    return first | {out: Row(cfg) for out, cfg in rows.items() if out not in first}


def train_rows(
    rows: dict[Path, Row],
    recorded: Path,
    executor: LocalExecutor | RayExecutor,
    accept_older: bool = False,
    resume_unfinished: bool = False,
) -> dict[Path, dict[str, Any]]:
    """Every row's result: finished in ``--runs`` or recorded, else trained on ``executor``;
    then, waiting for each, the rows another process was training (and any it left unfinished)."""
    results: dict[Path, dict[str, Any]] = {}
    jobs = []
    for out, row in rows.items():
        kept = None
        if not RunDir(out).result.exists():
            kept = recorded_result(
                row.cfg, out.name, recorded if row.may_read_recorded else None, accept_older
            )
        if kept is not None:
            results[out] = kept
        else:
            jobs.append(row_job(row.cfg, out, resume_unfinished))
    executor.run(jobs)
    for job in jobs:
        with claim(job.path, wait=True):
            if job.state != "done":  # trained by another process that stopped before the end
                job.work(job.state == "resume")
            results[job.path] = json.loads(RunDir(job.path).result.read_text())
    return results


def cell(success: float, errors: float) -> str:
    return f"{success:.2f} (err {errors:.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table", type=int, choices=(1, 2), default=1)
    parser.add_argument("--runs", type=Path, default=Path("runs/explorllm"))
    parser.add_argument("--scale", type=float, default=1.0, help="multiply every step budget")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--eval-every", type=int, default=2_500, help="scaled with --scale")
    parser.add_argument("--candidate-episodes", type=int, default=10)
    parser.add_argument(
        "--retrain",
        nargs="*",
        metavar="ROW",
        help=f"train these rows (e.g. SH-NO-eps0.2; every row when none is named) even if one is "
        f"recorded with the same config in {RECORDED.name}/; the named rows are trained first, in "
        "the order given, so the longest can be started first",
    )
    parser.add_argument(
        "--accept-older-rows",
        action="store_true",
        help=f"use a row recorded in {RECORDED.name}/ by other library code than this checkout's "
        "(marked * in the table) instead of training it again",
    )
    parser.add_argument(
        "--resume-unfinished",
        action="store_true",
        help="resume an unfinished row from its checkpoint (with a refilled replay buffer, which "
        "changes its curve; result.json names the step in resumed_at) instead of starting it "
        "over; this holds too for a Ray trial started again after its process or node died",
    )
    add_executor_options(parser)
    args = parser.parse_args()
    try:
        executor = make_executor(args, gpus_needed=False)
    except LgrlError as err:
        parser.error(str(err))
    base = ExplorllmConfig(
        seed=args.seed,
        eval_episodes=args.eval_episodes,
        candidate_episodes=args.candidate_episodes,
    )

    def budget(n: int) -> int:
        return max(1, int(n * args.scale))

    base = replace(base, warmup_steps=budget(base.warmup_steps), eval_every=budget(args.eval_every))
    columns = COLUMNS if args.table == 1 else {"SH-NO": COLUMNS["SH-NO"]}
    epsilons = TABLE_1_EPSILONS if args.table == 1 else TABLE_2_EPSILONS
    rows = {
        args.runs / f"{name}-eps{eps:g}-s{args.seed}": replace(
            base, task=task, layout=layout, steps=budget(steps), epsilon=eps
        )
        # Column by column: both epsilons of SH-NO first, so two processes finish a column together.
        for name, (task, layout, steps) in columns.items()
        for eps in epsilons
        if (name, eps) not in NOT_IN_PAPER
    }
    results = train_rows(
        rows_to_train_first(rows, args.retrain, args.seed),
        RECORDED,
        executor,
        args.accept_older_rows,
        args.resume_unfinished,
    )
    lines = ["| method | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    notes = []
    for eps in epsilons:
        cells = []
        for name in columns:
            out = args.runs / f"{name}-eps{eps:g}-s{args.seed}"
            if out not in results:
                cells.append("— (not in the paper)")
                continue
            r = results[out]
            cells.append(cell(r["success_rate"], r["low_level_error_rate"]))
            if "older_code" in r:
                cells[-1] += f" * (older code, {r['older_code'][:7]})"
            if args.table == 2:
                cells[-1] += (
                    f"; training return {r.get('train_return_mean', float('nan')):.2f} mean, "
                    f"{r.get('train_return_last', float('nan')):.2f} last interval"
                )
            held = r["heldout"]
            notes.append(
                f"{name} eps={eps:g}: held-out {cell(held['success_rate'], held['low_level_error_rate'])}, "
                f"{r['steps']} steps, wall {r.get('wall_s', float('nan')) / 60:.0f} min, "
                f"run {r.get('recorded', out)}"
            )
        label = "plain SAC (epsilon 0)" if eps == 0 else f"ExploRLLM (epsilon {eps:g})"
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if args.table == 1:
        for policy, label in CODE_ROWS.items():
            cells = []
            for name, (task, layout, _) in columns.items():
                r, held = (
                    evaluate_policy(
                        task, policy, base.eval_episodes, 20_000 + args.seed, layout, split
                    )
                    for split in ("train", "heldout")
                )
                cells.append(cell(r["success_rate"], r["low_level_error_rate"]))
                notes.append(
                    f"{name} {label}: held-out {cell(held['success_rate'], held['low_level_error_rate'])}"
                )
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    print("\n".join(lines))
    print("\n".join(f"- {n}" for n in notes))


if __name__ == "__main__":
    main()
