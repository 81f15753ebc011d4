"""``lgrl reward``: Text2Reward reward functions: check one, generate one with an LLM, show one.

``check`` runs a reward file in the sandbox over a short rollout of the task and prints what it
returned; ``generate`` asks an OpenAI-compatible server for a reward (``--llm openai``, cached like
``lgrl plan``) or prints the shipped one (``--llm replay``); ``show`` prints the environment
description a reward is written against and the task's shipped reward.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from lgrl.cli._args import (
    add_overwrite_option,
    check_overwrite,
    non_empty,
    output_file,
    positive_int,
    seed,
)
from lgrl.cli.main import subcommand_task_module_option
from lgrl.cli.plan import (
    API_KEY_ENV_VARS,
    LOCAL_LLM_HELP,
    add_llm_options,
    build_chat,
    refuse_llm_options_on_replay,
)
from lgrl.errors import InvalidOptionError

if TYPE_CHECKING:  # torch, the simulator and the LLM client load only when a command runs
    from lgrl.text2reward.check import RewardCheck


def register(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], common: argparse.ArgumentParser
) -> None:
    p = sub.add_parser(
        "reward",
        parents=[common],
        help="Text2Reward reward functions: check, generate with an LLM, show",
        description="Text2Reward (zero-shot) reward functions, run only inside lgrl's sandbox.",
    )
    actions = p.add_subparsers(dest="reward_command", metavar="ACTION", required=True)
    for add in (_register_check, _register_generate, _register_show):
        subcommand_task_module_option(add(actions))


def _register_check(
    actions: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    p = actions.add_parser(
        "check",
        help="run a reward file over a short rollout and print its statistics",
        description=(
            "Load FILE into the sandbox, score every step of a few episodes of TASK (one CPU env) "
            "and print the per-step reward's mean, std, min and max, the share of finite rewards "
            "and the time per call. Exit status 2, with one line, for a refused or failing reward "
            "or one that returned NaN/inf."
        ),
    )
    p.add_argument("task", help="task id (see `lgrl tasks`)")
    p.add_argument("file", nargs="?", type=Path, help="reward file (default: the shipped one)")
    p.add_argument("--episodes", type=positive_int, default=2, help="episodes to run (default 2)")
    p.add_argument("--policy", choices=("random", "zero"), default="random", help="actions to take")
    p.add_argument(
        "--max-steps",
        type=positive_int,
        help="steps per episode (default: the task profile's episode length)",
    )
    p.add_argument("--seed", type=seed, default=0, help="first episode seed")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_check)
    return p


def _register_generate(
    actions: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    p = actions.add_parser(
        "generate",
        help="write a reward with an LLM (or print the shipped one)",
        description=(
            "Ask an OpenAI-compatible server for TASK's compute_dense_reward (--llm openai): the "
            "answer's code is checked by the sandbox and run once on a synthetic state, and re-asked "
            "with the one-line problem at most twice. --llm replay (the default) prints the shipped "
            "reference reward and makes no LLM call."
        ),
    )
    p.add_argument("task", help="task id (see `lgrl tasks`)")
    add_llm_options(
        p,
        "replay: the shipped reward, no LLM call (default); openai: ask an OpenAI-compatible "
        "server" + LOCAL_LLM_HELP,
        "the reward's generation",
    )
    p.add_argument(
        "--instruction", type=non_empty, help="instruction for the prompt (default: the task's own)"
    )
    p.add_argument(
        "--numpy-only", action="store_true", help="tell the model to import math and numpy only"
    )
    p.add_argument(
        "--out", type=output_file, metavar="FILE", help="also write the reward file to FILE"
    )
    add_overwrite_option(p)
    p.epilog = f"The API key is read from {' or '.join(API_KEY_ENV_VARS)}."
    p.set_defaults(func=run_generate)
    return p


def _register_show(
    actions: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    p = actions.add_parser(
        "show",
        help="print the environment description and the shipped reward",
        description=(
            "Print the Pythonic environment description of TASK (the classes and attributes a "
            "reward reads), then its shipped reference reward if it has one."
        ),
    )
    p.add_argument("task", help="task id (see `lgrl tasks`)")
    p.set_defaults(func=run_show)
    return p


def run_check(args: argparse.Namespace) -> int:
    from lgrl.envs.batched import make_env
    from lgrl.envs.registry import get_adapter
    from lgrl.rollout import random_policy, zero_policy
    from lgrl.sandbox import SandboxError
    from lgrl.text2reward import EnvAbstraction, RewardFunction, check_reward, load_reward

    adapter = get_adapter(args.task)
    code = load_reward(args.task, args.file)
    steps = args.max_steps or adapter.profile().episode_steps
    robot = adapter.robot
    policy = zero_policy(robot) if args.policy == "zero" else random_policy(robot, args.seed)
    # The reward is checked and started before the simulator, so a refused file fails at once.
    with RewardFunction(code.source, EnvAbstraction(adapter)) as reward:
        reward.start()
        with make_env(args.task, 1, max_episode_steps=steps) as env:
            result = check_reward(reward, env, policy, args.episodes, seed=args.seed)
    if args.json:
        stats = {k: None if _is_nan(v) else v for k, v in result.to_dict().items()}
        print(json.dumps({"task": args.task, "file": code.origin, "policy": args.policy, **stats}))
    else:
        print(_check_text(args.task, code.origin, args.policy, result))
    if result.finite_fraction < 1.0:  # after the statistics, which say how often
        bad = round((1.0 - result.finite_fraction) * result.steps)
        raise SandboxError(
            f"reward code returned NaN or inf at {bad} of {result.steps} step(s); guard "
            "divisions, square roots and logarithms",
            reason="exception",
        )
    return 0


def _is_nan(value: float | int) -> bool:
    return isinstance(value, float) and math.isnan(value)


def _check_text(task: str, origin: str, policy: str, r: RewardCheck) -> str:
    def number(x: float) -> str:
        return "n/a" if _is_nan(x) else f"{x:.4g}"

    return "\n".join(
        [
            f"{task}: {origin}",
            f"{r.episodes} episode(s), {r.steps} step(s), {policy} policy",
            f"reward per step: mean {number(r.mean)}  std {number(r.std)}  "
            f"min {number(r.min)}  max {number(r.max)}",
            f"finite (no NaN/inf): {100 * r.finite_fraction:.1f} % of steps",
            f"time per call: {r.call_ms_mean:.2f} ms mean, {r.call_ms_max:.2f} ms max "
            f"(sandbox start {r.startup_s:.2f} s)",
        ]
    )


def run_generate(args: argparse.Namespace) -> int:
    from lgrl.envs.registry import get_adapter
    from lgrl.llm import CallStats
    from lgrl.text2reward import EnvAbstraction, RewardGenerator, load_reward
    from lgrl.text2reward.store import save_reward

    adapter = get_adapter(args.task)
    if args.out:
        check_overwrite(args.out, args.overwrite)
    refuse_llm_options_on_replay(args)
    if args.llm == "replay":
        if args.instruction or args.numpy_only:
            raise InvalidOptionError(
                "--instruction and --numpy-only need --llm openai or local; the shipped reward is fixed"
            )
        text, stats = load_reward(args.task).source, CallStats()
    else:
        chat, model = build_chat(args)
        generator = RewardGenerator(
            chat, model=model, allow_torch=not args.numpy_only, deadline_s=args.deadline
        )
        reward = generator.generate(EnvAbstraction(adapter), args.instruction, args.started)
        text = reward.file_text()
        stats = chat.stats
    if args.out:
        save_reward(text, args.out)
    print(text, end="" if text.endswith("\n") else "\n")
    notes = [stats.summary()]
    if args.out:
        notes.append(f"wrote {args.out}")
    print("\n".join(notes), file=sys.stderr)
    return 0


def run_show(args: argparse.Namespace) -> int:
    from lgrl.envs.registry import get_adapter
    from lgrl.text2reward import EnvAbstraction, RewardFileError, describe, load_reward

    abstraction = EnvAbstraction(get_adapter(args.task))
    print(f"# Environment description of {args.task} (what a reward function reads)\n")
    print(describe(abstraction))
    try:
        code = load_reward(args.task)
    except RewardFileError as err:
        print(f"lgrl reward show: {err}", file=sys.stderr)
        return 0
    print(f"\n# Shipped reward: {code.origin}\n")
    print(code.source, end="" if code.source.endswith("\n") else "\n")
    return 0
