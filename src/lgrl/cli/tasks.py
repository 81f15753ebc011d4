"""``lgrl tasks``: the tasks lgrl knows, with what planners may reference in each."""

from __future__ import annotations

import argparse
import json
from typing import Any


def register(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], common: argparse.ArgumentParser
) -> None:
    p = sub.add_parser(
        "tasks",
        parents=[common],
        help="list tasks with their instruction, objects, keypoints and axes",
        description="List every task with its id, instruction, objects, keypoints and axes.",
    )
    p.add_argument("--json", action="store_true", help="print a JSON list")
    p.set_defaults(func=run)


def task_entries() -> list[dict[str, Any]]:
    from lgrl.envs.registry import get_adapter, task_ids

    entries = []
    for task_id in task_ids():
        adapter = get_adapter(task_id)
        entry = adapter.scene().to_dict()
        entry["maniskill_id"] = adapter.maniskill_id
        entry["maniskill_episode_steps"] = adapter.default_episode_steps
        entry["episode_steps"] = adapter.profile().episode_steps
        entry["module"] = type(adapter).__module__
        entries.append(entry)
    return entries


def run(args: argparse.Namespace) -> int:
    entries = task_entries()
    if args.json:
        print(json.dumps(entries, indent=2))
        return 0
    for entry in entries:
        print(
            f"{entry['id']}  ({entry['episode_steps']} steps; "
            f"ManiSkill's own: {entry['maniskill_episode_steps']})"
        )
        print(f"  instruction: {entry['instruction']}")
        for obj in entry["objects"]:
            print(f"  {obj['name']} ({obj['role']}): {obj['description']}")
            print(f"    keypoints: {', '.join(obj['keypoints']) or '-'}")
            print(f"    axes:      {', '.join(obj['axes']) or '-'}")
        print()
    return 0
