"""Wall time of one benchmark grid with the local executor and with Ray on the same machine
(issue 22's closing figure), measured side by side in one run.

    .venv/bin/python benchmarks/ray_wall_time.py --out DIR            # PickCube, 2 plan sets x 2 seeds
    .venv/bin/python benchmarks/ray_wall_time.py --out DIR --steps 30000 --seeds 0 1 2

Both go through ``lgrl bench sample-efficiency`` as a user runs it: ``--executor local`` trains
the runs one after another in one process; ``--executor ray`` starts a Ray cluster of this machine
(all its CPUs, Ray's own start-up included in its time) and trains as many runs at once as it
has CPUs. It prints both wall times, their ratio, and what the grid would take on N such nodes
(the runs divided over N x cpus slots, each as long as the longest one here). Run it on an
otherwise idle machine: the local executor uses one core, Ray all of them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

from lgrl.bench.layout import BenchDir

LGRL = str(Path(sys.executable).with_name("lgrl"))


def grid(args: argparse.Namespace, out: Path) -> list[str]:
    return [
        LGRL, "bench", "sample-efficiency", "--tasks", *args.tasks, "--methods", *args.methods,
        "--plan-sets", *args.plan_sets,
        "--steps", str(args.steps), "--seeds", *map(str, args.seeds), "--num-envs", "1",
        "--out", str(out),
    ]  # fmt: skip


def timed(command: list[str]) -> float:
    started = time.monotonic()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return time.monotonic() - started


def longest_run_s(out: Path) -> float:
    """The longest single run's training time, from its ``result.json`` (``wall_s``)."""
    times = [
        json.loads(path.read_text()).get("wall_s", 0.0)
        for path in BenchDir(out).root.glob("runs/**/result.json")
    ]
    return max(times, default=0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="a new folder for both grids")
    parser.add_argument("--tasks", nargs="+", default=["PickCube-v1"])
    parser.add_argument("--methods", nargs="+", default=["llm-only", "lgrl-td3"])
    parser.add_argument("--plan-sets", nargs="+", default=["gpt4o", "reference"])
    parser.add_argument("--steps", type=int, default=3000, help="env steps per trained run")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--nodes", type=int, nargs="+", default=[2, 4, 8])
    args = parser.parse_args()
    if args.out.exists():
        parser.error(f"--out {args.out} exists; give a new folder (both grids train from scratch)")

    local_s = timed(grid(args, args.out / "local"))
    ray_s = timed(
        [*grid(args, args.out / "ray"), "--executor", "ray", "--storage", str(args.out / "st")]
    )
    cpus = os.cpu_count() or 1  # a local Ray cluster takes every CPU of the machine
    runs = len(list(BenchDir(args.out / "local").root.glob("runs/**/result.json")))
    longest = longest_run_s(args.out / "local")
    print(f"grid: {runs} runs ({' '.join(args.tasks)}; {' '.join(args.methods)}; plan sets "
          f"{' '.join(args.plan_sets)}; seeds "
          f"{' '.join(map(str, args.seeds))}; {args.steps} env steps)")  # fmt: skip
    print(f"local executor: {local_s:.0f} s")
    print(f"Ray, {cpus} CPUs: {ray_s:.0f} s  (local / Ray = {local_s / ray_s:.2f})")
    for nodes in args.nodes:
        waves = math.ceil(runs / (nodes * cpus))
        print(f"on {nodes} nodes of {cpus} CPUs: about {waves * longest:.0f} s "
              f"({waves} wave(s) of the longest run, {longest:.0f} s)")  # fmt: skip


if __name__ == "__main__":
    main()
