"""``lgrl tasks``: the tasks lgrl knows, with what planners may reference in each."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def register(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], common: argparse.ArgumentParser
) -> None:
    p = sub.add_parser(
        "tasks",
        parents=[common],
        help="list tasks with their instruction, objects (and their roles), keypoints and axes",
        description="List every task with its id, instruction, objects, keypoints and axes. Each "
        "object has a role that says what a plan may do with it: graspable (picked and carried), "
        "movable (a free body that is not grasped), fixed (part of the static scene), goal marker "
        "(a point in space, no body) or jointed part (grasped, moves along its joint). Tasks come "
        "from lgrl, from installed packages ('lgrl.tasks' entry points) and from --task-module.",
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
        entry["source"] = _source_file(type(adapter).__module__)
        entries.append(entry)
    return entries


def _source_file(module: str) -> str | None:
    """The file a task's adapter is defined in (a task file's module name is made up)."""
    found = sys.modules.get(module)
    path = getattr(found, "__file__", None)
    return str(Path(path).resolve()) if path else None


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
            if joint := obj.get("joint"):
                print(f"    joint:     {joint['type']} along {obj['name']}.{joint['axis']}")
            print(f"    keypoints: {', '.join(obj['keypoints']) or '-'}")
            print(f"    axes:      {', '.join(obj['axes']) or '-'}")
        if entry["source"]:
            print(f"  defined in: {entry['source']}")
        print()
    return 0
