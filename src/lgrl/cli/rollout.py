"""``lgrl rollout``: run episodes of a task under a simple policy and report success."""

from __future__ import annotations

import argparse
import json

from lgrl.cli._args import positive_int, seed


def register(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], common: argparse.ArgumentParser
) -> None:
    p = sub.add_parser(
        "rollout",
        parents=[common],
        help="run episodes under a simple policy (zero or random actions)",
        description="Run episodes of TASK under a simple policy and print the success rate.",
    )
    p.add_argument("task", help="task id (see 'lgrl tasks')")
    p.add_argument("--policy", choices=("zero", "random"), default="random", help="actions to take")
    p.add_argument("--episodes", type=positive_int, default=4, help="episodes to run")
    p.add_argument("--num-envs", type=positive_int, default=1, help="parallel envs")
    p.add_argument("--seed", type=seed, default=0, help="first episode seed")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from lgrl.envs.batched import make_env
    from lgrl.envs.registry import get_adapter
    from lgrl.rollout import random_policy, run_episodes, zero_policy

    robot = get_adapter(args.task).robot
    policy = zero_policy(robot) if args.policy == "zero" else random_policy(robot, args.seed)
    with (
        make_env(args.task, args.num_envs) as env,
        tqdm(
            total=args.episodes, desc=f"{args.task} {args.policy}", unit="ep", disable=args.json
        ) as bar,
    ):
        result = run_episodes(
            env, policy, args.episodes, seed=args.seed, on_episode=lambda r: bar.update(1)
        )
    summary = {"task": args.task, "policy": args.policy, **result.to_dict()}
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"{args.task} ({args.policy} policy): success {result.success_rate:.2f} over {result.episodes} episodes"
        )
    return 0
