"""``lgrl tasks``: the tasks lgrl knows, with what planners may reference in each."""

from __future__ import annotations

import argparse
import json

from lgrl.envs.registry import TASK_IDS, get_adapter


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "tasks",
        help="list tasks with their instruction, objects, keypoints and axes",
        description="List every task with its id, instruction, objects, keypoints and axes.",
    )
    p.add_argument("--json", action="store_true", help="print a JSON list")
    p.set_defaults(func=run)


def task_entries() -> list[dict]:
    entries = []
    for task_id in TASK_IDS:
        adapter = get_adapter(task_id)
        entry = adapter.scene().to_dict()
        entry["maniskill_id"] = adapter.maniskill_id
        entry["episode_steps"] = adapter.default_episode_steps
        entry["reference_episode_steps"] = adapter.reference_episode_steps
        entries.append(entry)
    return entries


def run(args: argparse.Namespace) -> int:
    entries = task_entries()
    if args.json:
        print(json.dumps(entries, indent=2))
        return 0
    for entry in entries:
        print(
            f"{entry['id']}  ({entry['episode_steps']} steps; LGRL reference: {entry['reference_episode_steps']})"
        )
        print(f"  instruction: {entry['instruction']}")
        for obj in entry["objects"]:
            print(f"  {obj['name']}: {obj['description']}")
            print(f"    keypoints: {', '.join(obj['keypoints']) or '-'}")
            print(f"    axes:      {', '.join(obj['axes']) or '-'}")
        print()
    return 0
