"""What carries a trained LGRL run's gain: the affordance selector's choice, or the residual.

For each run directory, over the same evaluation episodes (``--seed``, ``--episodes``):

- LLM-only: the run's plan with a zero residual, alternatives drawn uniformly;
- pinned: the same base policy pinned to the alternative the trained run chose most often for each
  step with more than one (``lgrl eval --alternative J:I``): the selector's whole contribution;
- LGRL: the trained run (its residual and its selector's evaluation rule).

The selector's share of the gain is pinned - LLM-only, the residual's is LGRL - pinned. Every
figure comes from ``lgrl eval --json`` run here; nothing is read from elsewhere.

    .venv/bin/python benchmarks/gain_attribution.py RUN_DIR [RUN_DIR ...] [--episodes 50]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Any


def lgrl_eval(task: str, args: list[str], episodes: int, seed: int) -> dict[str, Any]:
    """``lgrl eval TASK ARGS --json`` as a dict (its error line is passed on as it is)."""
    command = ["lgrl", "eval", task, *args, "--episodes", str(episodes), "--seed", str(seed)]
    done = subprocess.run([*command, "--json"], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        sys.exit(f"{' '.join(command)} failed: {done.stderr.strip().splitlines()[-1:]}")
    result: dict[str, Any] = json.loads(done.stdout)
    return result


def most_chosen(result: dict[str, Any]) -> dict[int, int]:
    """Per step with alternatives, the one the evaluated policy took in most episodes."""
    counts: dict[int, Counter[int]] = {}
    for row in result.get("by_alternative", []):
        counts.setdefault(int(row["primitive"]), Counter())[int(row["alternative"])] += int(
            row["episodes"]
        )
    return {j: c.most_common(1)[0][0] for j, c in counts.items() if c}


def attribute(run: Path, episodes: int, seed: int) -> dict[str, Any]:
    config = json.loads((run / "config.json").read_text(encoding="utf-8"))
    task = config["task"]
    modules = [arg for m in config.get("task_modules", []) for arg in ("--task-module", m)]
    base = ["--policy", "base", "--plan", str(run / "plan.json"), *modules]
    llm_only = lgrl_eval(task, base, episodes, seed)
    trained = lgrl_eval(task, ["--policy", str(run)], episodes, seed)
    choice = most_chosen(trained)
    pins = [arg for j, i in sorted(choice.items()) for arg in ("--alternative", f"{j}:{i}")]
    pinned = lgrl_eval(task, base + pins, episodes, seed) if pins else llm_only
    return {
        "run": str(run),
        "task": task,
        "plan": config.get("plan") or config.get("plan_set"),
        "residual": (config.get("residual") or {}).get("mode", "action"),
        "llm_only": llm_only["success_rate"],
        "pinned": pinned["success_rate"],
        "pinned_to": {str(j): i for j, i in choice.items()},
        "lgrl": trained["success_rate"],
        "selector_gain": pinned["success_rate"] - llm_only["success_rate"],
        "residual_gain": trained["success_rate"] - pinned["success_rate"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed (default: 0)")
    parser.add_argument("--json", action="store_true", help="one JSON object per run")
    args = parser.parse_args()
    rows = [attribute(run, args.episodes, args.seed) for run in args.runs]
    if args.json:
        for row in rows:
            print(json.dumps(row))
        return
    print(f"{args.episodes} evaluation episodes per policy, seed {args.seed}\n")
    print("| task | plan | residual | LLM-only | base pinned to the selector's choice | LGRL "
          "| selector's gain | residual's gain |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['task']} | {Path(str(r['plan'])).name} | {r['residual']} | {r['llm_only']:.2f} "
            f"| {r['pinned']:.2f} {r['pinned_to'] or ''} | {r['lgrl']:.2f} "
            f"| {r['selector_gain']:+.2f} | {r['residual_gain']:+.2f} |"
        )


if __name__ == "__main__":
    main()
