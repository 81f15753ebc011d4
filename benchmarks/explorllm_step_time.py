"""Wall time of one ExploRLLM RL step (one pick or place primitive + the top-down RGB-D render).

    .venv/bin/python benchmarks/explorllm_step_time.py                      # 100 steps, SH, NO
    .venv/bin/python benchmarks/explorllm_step_time.py --task LettersToBowls-v1 --layout AO

The scripted expert (``oracle_action``) drives the env so that picks attach and places settle, as
in training's successful steps; episodes reset when they end (resets are timed apart). Besides the
step's median / p90 it splits the time into the primitive (``execute``: physics, contact reads) and
the observation (``get_obs``: render and readback), measured on separate calls. Wall-clock
figures: noisy on a shared machine, reported as measured; the target is a median <= 100 ms.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import gymnasium as gym

from lgrl.explorllm.tabletop import oracle_action

TARGET_MS = 100.0


def _p90(values: list[float]) -> float:
    return sorted(values)[int(0.9 * (len(values) - 1))]


def measure(task: str, layout: str, steps: int, camera_size: int) -> dict[str, Any]:
    env = gym.make(task, sim_backend="cpu", layout=layout, camera_size=camera_size)
    u = env.unwrapped
    step_ms, exec_ms, obs_ms, reset_ms = [], [], [], []
    seed = 0
    env.reset(seed=seed)
    for _ in range(3):  # warm-up: first renders and contact reads
        env.step(oracle_action(u))
    env.reset(seed=seed)
    while len(step_ms) < steps:
        action = oracle_action(u)
        start = time.perf_counter()
        _, _, term, trunc, _ = env.step(action)
        step_ms.append(1000 * (time.perf_counter() - start))
        # The same two parts on their own: a primitive without observation, then an observation.
        if bool(term[0]) or bool(trunc[0]):
            seed += 1
            start = time.perf_counter()
            env.reset(seed=seed)
            reset_ms.append(1000 * (time.perf_counter() - start))
            continue
        action = oracle_action(u)
        start = time.perf_counter()
        u.execute(action[:, 0], action[:, 1:])
        exec_ms.append(1000 * (time.perf_counter() - start))
        start = time.perf_counter()
        u.get_obs()
        obs_ms.append(1000 * (time.perf_counter() - start))
        if u.evaluate()["success"].all():
            seed += 1
            start = time.perf_counter()
            env.reset(seed=seed)
            reset_ms.append(1000 * (time.perf_counter() - start))
    env.close()
    return {
        "task": task,
        "layout": layout,
        "camera": f"{camera_size}x{camera_size}",
        "steps": len(step_ms),
        "step_median_ms": round(statistics.median(step_ms), 1),
        "step_p90_ms": round(_p90(step_ms), 1),
        "primitive_median_ms": round(statistics.median(exec_ms), 1) if exec_ms else None,
        "observation_median_ms": round(statistics.median(obs_ms), 1) if obs_ms else None,
        "reset_median_ms": round(statistics.median(reset_ms), 1) if reset_ms else None,
        "target_ms": TARGET_MS,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="PlaceLetterInBowl-v1")
    parser.add_argument("--layout", default="NO", choices=["NO", "AO"])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--camera-size", type=int, default=128)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    row = measure(args.task, args.layout, args.steps, args.camera_size)
    if args.json:
        print(json.dumps(row))
        return
    verdict = "ok" if row["step_median_ms"] <= TARGET_MS else "over target"
    print(
        f"{row['task']} {row['layout']} camera {row['camera']}: one RL step over {row['steps']} "
        f"steps: median {row['step_median_ms']} ms, p90 {row['step_p90_ms']} ms "
        f"({verdict}, target <= {TARGET_MS:.0f} ms)\n"
        f"  primitive alone (execute) median {row['primitive_median_ms']} ms; "
        f"observation alone (get_obs: render + readback) median {row['observation_median_ms']} ms; "
        f"reset median {row['reset_median_ms']} ms"
    )


if __name__ == "__main__":
    main()
