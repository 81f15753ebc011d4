"""Median wall time of one env reset per task, on the CPU backend (one in-process env).

    .venv/bin/python benchmarks/reset_time.py                 # every registered task
    .venv/bin/python benchmarks/reset_time.py --tasks TakeLidOffSaucepan-v1 --resets 50

Resets are unseeded, as the training loop's auto-resets are (a seeded reset also re-draws a task's
random sizes, e.g. PegInsertionSide's 140 ms reconfiguration). Wall-clock figures: noisy, reported
as measured; the target the issues set is < 50 ms.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from lgrl.envs.batched import make_env
from lgrl.envs.registry import task_ids

TARGET_MS = 50.0


def median_reset_ms(task: str, resets: int, warmup: int = 3) -> tuple[float, float]:
    with make_env(task, 1, vectorization="sync") as env:
        env.reset(seed=0)
        times = []
        for i in range(warmup + resets):
            start = time.perf_counter()
            env.reset()
            if i >= warmup:
                times.append(1000 * (time.perf_counter() - start))
    return statistics.median(times), max(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", default=None, help="comma list (default: every task)")
    parser.add_argument("--resets", type=int, default=20)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    tasks = args.tasks.split(",") if args.tasks else task_ids()
    rows = {}
    for task in tasks:
        median, worst = median_reset_ms(task, args.resets)
        rows[task] = {"median_ms": round(median, 2), "max_ms": round(worst, 2)}
    if args.json:
        print(json.dumps({"resets": args.resets, "target_ms": TARGET_MS, "tasks": rows}))
        return
    for task, row in rows.items():
        verdict = "ok" if row["median_ms"] < TARGET_MS else "over target"
        print(
            f"{task:<28} median {row['median_ms']:7.2f} ms  max {row['max_ms']:7.2f} ms  "
            f"({verdict}, target < {TARGET_MS:.0f} ms)"
        )


if __name__ == "__main__":
    main()
