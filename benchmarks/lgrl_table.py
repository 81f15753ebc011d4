"""Train and evaluate the LGRL configurations and print one table of what was measured.

    .venv/bin/python benchmarks/lgrl_table.py                     # every row (hours on 2 CPU cores)
    .venv/bin/python benchmarks/lgrl_table.py --only pick-td3,llm-only
    .venv/bin/python benchmarks/lgrl_table.py --scale 0.05        # a quick smoke run of the same rows

Runs live under ``--runs`` (default ``runs/benchmark``): a finished run is read back, an interrupted
one resumes from its checkpoint, so the script can be stopped and started again. Episode lengths
are each task profile's: the LGRL reference's for PickCube 30, StackCube 40, PegInsertionSide 75
control steps, because the figures are compared with the reference's; the RLBench-analog tasks
their own (TakeLidOffSaucepan 50, PutBoxInCupboard 150, TakeUmbrella 60, OpenDrawer 40). One seed; figures on a shared 2-core machine are noisy.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

from lgrl.envs.registry import get_adapter
from lgrl.planning.store import load_plan
from lgrl.train.config import TrainConfig
from lgrl.train.evaluate import evaluate, make_eval_env
from lgrl.train.rundir import RunDir
from lgrl.train.trainer import Trainer


@dataclass(frozen=True)
class TrainRow:
    name: str
    task: str
    algo: str
    steps: int
    target: float  # evaluation success to reach "within" ``steps``
    eval_every: int


TRAIN_ROWS = (
    TrainRow("pick-td3", "PickCube-v1", "td3", 15_000, 0.95, 2_500),
    TrainRow("stack-td3", "StackCube-v1", "td3", 100_000, 0.90, 10_000),
    TrainRow("peg-td3", "PegInsertionSide-v1", "td3", 200_000, 0.0, 20_000),
    TrainRow("pick-ppo", "PickCube-v1", "ppo", 200_000, 0.90, 20_000),
    TrainRow("lid-td3", "TakeLidOffSaucepan-v1", "td3", 50_000, 0.90, 5_000),
    TrainRow("box-td3", "PutBoxInCupboard-v1", "td3", 200_000, 0.80, 20_000),
    TrainRow("umbrella-td3", "TakeUmbrellaOutOfUmbrellaStand-v1", "td3", 50_000, 0.80, 5_000),
    TrainRow("drawer-td3", "OpenDrawer-v1", "td3", 30_000, 0.90, 5_000),
)
LLM_ONLY_TASKS = (
    "PickCube-v1",
    "StackCube-v1",
    "PegInsertionSide-v1",
    "TakeLidOffSaucepan-v1",
    "PutBoxInCupboard-v1",
    "TakeUmbrellaOutOfUmbrellaStand-v1",
    "OpenDrawer-v1",
)


def llm_only_success(task: str, episodes: int, seed: int) -> float:
    """The base policy with zero residual; alternatives drawn uniformly (no critic)."""
    profile = get_adapter(task).profile()
    plan = load_plan(task)
    with make_eval_env(task, plan, profile.episode_steps, profile.residual, None, seed=seed) as env:
        return evaluate(env, None, episodes, seed=seed).success_rate


def train_row(row: TrainRow, runs: Path, scale: float, seed: int) -> dict:
    steps = max(1_000, int(row.steps * scale))
    config = TrainConfig(
        task=row.task,
        algo=row.algo,
        total_steps=steps,
        seed=seed,
        eval_every=max(500, int(row.eval_every * scale)),
        checkpoint_every=max(500, int(row.eval_every * scale)),
        video_episodes=0,
    )
    if scale < 1:
        config.td3.learning_starts = min(config.td3.learning_starts, steps // 3)
    run_dir = RunDir(runs / f"{row.name}-s{seed}-x{scale:g}")
    if not run_dir.result.exists():
        Trainer(config, run_dir, resume=run_dir.checkpoint.exists()).run()
    result = run_dir.read_json(run_dir.result)
    metrics = run_dir.read_metrics()
    llm_only = result["llm_only_success"]
    reached = [m["step"] for m in metrics if m["success_rate"] >= row.target]
    worst = min(m["success_rate"] for m in metrics)
    last = metrics[-1]
    selector = {
        k: round(v, 3) for k, v in last.items() if k.startswith(("selector/p", "selector/chosen"))
    }
    starts = run_dir.read_json(run_dir.provenance) if run_dir.provenance.exists() else []
    commits = sorted({str(s.get("git_commit")) for s in starts}) or ["unrecorded"]
    return {
        "row": row.name,
        "task": row.task,
        "algo": row.algo,
        "steps": int(last["step"]),
        "final_success": last["success_rate"],
        "llm_only_at_start": llm_only,
        "target": row.target,
        "first_step_at_target": int(reached[0]) if reached else None,
        "worst_eval": worst,
        "worst_minus_llm_only": round(worst - llm_only, 3),
        "train_sps": round(last.get("sps", 0.0), 1),
        "selector_p_final": selector,
        "run_dir": str(run_dir.root),
        "code": commits,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    names = ["llm-only"] + [r.name for r in TRAIN_ROWS]
    parser.add_argument(
        "--only", default=",".join(names), help=f"comma list of: {', '.join(names)}"
    )
    parser.add_argument("--runs", type=Path, default=Path("runs/benchmark"))
    parser.add_argument(
        "--scale", type=float, default=1.0, help="multiply every step budget (smoke runs)"
    )
    parser.add_argument("--episodes", type=int, default=50, help="LLM-only evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    wanted = set(args.only.split(","))
    unknown = wanted - set(names)
    if unknown:
        parser.error(f"unknown rows {sorted(unknown)}; choose from {names}")
    report: dict = {"scale": args.scale, "seed": args.seed, "llm_only": {}, "training": []}
    if "llm-only" in wanted:
        for task in LLM_ONLY_TASKS:
            report["llm_only"][task] = llm_only_success(task, args.episodes, 10_000 + args.seed)
    for row in TRAIN_ROWS:
        if row.name in wanted:
            report["training"].append(train_row(row, args.runs, args.scale, args.seed))
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f"\nLLM-only success ({args.episodes} episodes, reference episode lengths)")
    for task, success in report["llm_only"].items():
        print(f"  {task:<22} {success:.2f}")
    print(
        "\nrow         steps   final  LLM-only  target  first step at target  worst-LLM  sps"
        "  code     selector p"
    )
    for r in report["training"]:
        first = r["first_step_at_target"] if r["first_step_at_target"] is not None else "never"
        print(
            f"{r['row']:<10} {r['steps']:>7}  {r['final_success']:>5.2f}  {r['llm_only_at_start']:>8.2f}"
            f"  {r['target']:>6.2f}  {first!s:>20}  {r['worst_minus_llm_only']:>+9.2f}"
            f"  {r['train_sps']:>4.0f}  {'+'.join(c[:7] for c in r['code']):<7}"
            f"  {r['selector_p_final'] or '-'}"
        )


if __name__ == "__main__":
    main()
