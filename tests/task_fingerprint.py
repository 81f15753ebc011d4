"""What each built-in LGRL task shows a planner and a learner under fixed seeds: its scene text,
its object frames (every keypoint and axis in the world) and the residual env's observations,
rewards and success over the first steps of its shipped plan. ``test_task_fingerprints`` compares
them with the record in ``tests/data/task_fingerprints.json``, so that a refactor of how tasks are
declared is shown to change none of them.

    .venv/bin/python tests/task_fingerprint.py --write    # re-record (only for an intended change)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import torch

RECORD = Path(__file__).parent / "data" / "task_fingerprints.json"
SEED = 7
STEPS = 12
DIGITS = 5


def _rounded(t: torch.Tensor) -> list[Any]:
    values: list[Any] = torch.round(t.detach().double().cpu(), decimals=DIGITS).tolist()
    return values


def fingerprint(task_id: str) -> dict[str, Any]:
    """The task's scene text, frames at reset and its first :data:`STEPS` zero-residual steps."""
    from lgrl.envs.batched import make_env
    from lgrl.envs.scene import resolve_axis, resolve_keypoint
    from lgrl.planning.store import load_plan
    from lgrl.residual.env import ResidualEnv

    plan = load_plan(task_id)
    with ResidualEnv(make_env(task_id, 1), plan) as env:
        scene = env.adapter.scene()
        obs, state = env.reset(seed=SEED)
        frames = env.adapter.frames(state)
        device = state.tcp_pose.device
        record: dict[str, Any] = {
            "scene": scene.to_dict(),
            "keypoints": {r: _rounded(resolve_keypoint(frames, r)) for r in scene.keypoint_refs()},
            "axes": {r: _rounded(resolve_axis(frames, r, 1, device)) for r in scene.axis_refs()},
            "obs": [_rounded(obs)],
            "reward": [],
            "success": [],
        }
        action = torch.zeros(1, env.action_dim)
        for _ in range(STEPS):
            out = env.step(action)
            record["obs"].append(_rounded(out.obs))
            record["reward"].append(_rounded(out.reward))
            record["success"].append(out.info["success"].tolist())
    return record


def builtin_tasks() -> list[str]:
    from lgrl.envs.registry import task_ids

    return task_ids()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="re-record tests/data")
    args = parser.parse_args()
    record = {task: fingerprint(task) for task in builtin_tasks()}
    if args.write:
        RECORD.write_text(json.dumps(record, indent=0) + "\n", encoding="utf-8")
        print(f"wrote {RECORD} ({len(record)} tasks)")
    else:
        print(json.dumps({t: len(r["obs"]) for t, r in record.items()}))


if __name__ == "__main__":
    main()
