"""``lgrl tasks``: the tasks lgrl knows, with what planners may reference in each."""

from __future__ import annotations

import argparse
import json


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
    p.add_argument(
        "--refresh",
        action="store_true",
        help="rebuild the cached listing (it is rebuilt by itself when a task's file changes)",
    )
    # The listing loads --task-module files itself, and only when its cache is out of date.
    p.set_defaults(func=run, loads_task_modules=True)


def run(args: argparse.Namespace) -> int:
    from lgrl.envs.catalog import task_entries
    from lgrl.explorllm.tasks import TABLETOP_TASKS, listing

    entries = [
        {**e, "method": "lgrl"} for e in task_entries(args.task_module, refresh=args.refresh)
    ]
    if args.json:
        print(json.dumps(entries + listing(), indent=2))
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
    print("ExploRLLM tabletop tasks (letters and bowls, suction primitives; train with --method")
    print("explorllm):")
    for task in TABLETOP_TASKS.values():
        print(f"{task.task_id}  ({task.episode_steps} steps, {task.horizon})")
        print(f"  instruction: {task.instruction}")
    return 0
