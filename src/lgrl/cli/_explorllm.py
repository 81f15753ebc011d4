"""The ExploRLLM side of ``lgrl train`` and ``lgrl eval`` (the letters-and-bowls tasks).

Not a sub-command of its own (the leading underscore keeps it out of the command list): the
tabletop tasks train and evaluate through the same two commands as every other task.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lgrl.explorllm.train import ExplorllmConfig

from lgrl.cli._args import non_negative_int, positive_float_at_most, positive_int
from lgrl.explorllm.tasks import TABLETOP_TASKS
from lgrl.train.bounds import MOST_RATIOS

#: The tabletop tasks (``lgrl.explorllm.tasks``, which needs no simulator import).
EXPLORLLM_TASKS = tuple(TABLETOP_TASKS)


def add_train_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group(
        "ExploRLLM (--method explorllm, tasks " + ", ".join(EXPLORLLM_TASKS) + ")"
    )
    g.add_argument(
        "--epsilon",
        type=float,
        default=None,
        help="chance of the code policy's action (default: 0.2)",
    )
    g.add_argument(
        "--warmup-steps",
        type=non_negative_int,
        default=None,
        help="plain-SAC steps first (default: 20000)",
    )
    g.add_argument(
        "--layout", choices=("NO", "AO"), default=None, help="table layout (default: NO)"
    )
    g.add_argument(
        "--high-level",
        default=None,
        metavar="FILE",
        help="high-level code (default: the shipped one)",
    )
    g.add_argument(
        "--low-level",
        action="append",
        default=None,
        metavar="FILE",
        help="low-level candidate; repeatable (default: shipped)",
    )
    g.add_argument(
        "--updates-per-step",
        type=positive_float_at_most(MOST_RATIOS["utd_ratio"]),
        default=None,
        help="SAC updates per RL step (default: 1)",
    )
    g.add_argument(
        "--code-candidates",
        type=positive_int,
        default=3,
        help="candidates to ask an LLM for",
    )
    g.add_argument(
        "--candidate-episodes",
        type=positive_int,
        default=None,
        help="rollouts scoring a candidate (default: 10)",
    )


def check_method_fits_task(args: argparse.Namespace) -> None:
    from lgrl.errors import InvalidOptionError

    tabletop = args.task in EXPLORLLM_TASKS
    if tabletop and args.method != "explorllm":
        raise InvalidOptionError(
            f"{args.task} is an ExploRLLM task: train it with --method explorllm"
        )
    if not tabletop and args.method == "explorllm":
        raise InvalidOptionError(
            f"--method explorllm runs on {', '.join(EXPLORLLM_TASKS)}, not {args.task}"
        )
    explorllm_only = (
        "epsilon", "warmup_steps", "layout", "high_level", "low_level", "updates_per_step",
        "candidate_episodes", "deadline",
    )  # fmt: skip
    given = [name for name in explorllm_only if getattr(args, name, None) is not None]
    if getattr(args, "llm", "replay") != "replay" and not tabletop:
        given.insert(0, "llm")
    if given and not tabletop:
        flag = "--" + given[0].replace("_", "-")
        raise InvalidOptionError(f"{flag} goes with --method explorllm")
    if tabletop:
        from lgrl.cli.plan import refuse_llm_options_on_replay

        refuse_llm_options_on_replay(args)


def train(args: argparse.Namespace) -> int:
    from lgrl.errors import InvalidOptionError
    from lgrl.explorllm.train import ExplorllmConfig, ExplorllmTrainer
    from lgrl.train.rundir import RunDir

    lgrl_only = {
        "--algo": args.algo, "--plan": args.plan, "--plan-set": args.plan_set,
        "--demos": args.demos, "--reward-file": args.reward_file, "--utd": args.utd,
        "--episode-steps": args.episode_steps, "--gamma": args.gamma,
        "--normalize-obs": args.normalize_obs,
    }  # fmt: skip
    given = [flag for flag, value in lgrl_only.items() if value is not None]
    if given:
        raise InvalidOptionError(
            f"{given[0]} goes with the LGRL tasks and their baselines, not --method explorllm"
        )
    out = Path(args.out or f"runs/{args.task}-explorllm-s{args.seed}")
    cfg = ExplorllmConfig(task=args.task, seed=args.seed, eval_every=args.eval_every)
    if args.resume:
        from lgrl.explorllm.train import config_from_run

        cfg = config_from_run(out, args.task)
    for name, flag in (
        ("epsilon", "epsilon"),
        ("warmup_steps", "warmup_steps"),
        ("layout", "layout"),
        ("high_level", "high_level"),
        ("low_level", "low_level"),
        ("updates_per_step", "updates_per_step"),
        ("candidate_episodes", "candidate_episodes"),
    ):
        value = getattr(args, flag, None)
        if value is not None:
            setattr(cfg, name, value)
    if args.steps is not None:
        # --steps is every method's total env steps; the config counts the steps after warm-up.
        if args.steps <= cfg.warmup_steps:
            raise InvalidOptionError(
                f"--steps {args.steps} is the run's total, warm-up included: it must exceed the "
                f"{cfg.warmup_steps} warm-up steps (or lower --warmup-steps)"
            )
        cfg.steps = args.steps - cfg.warmup_steps
    if args.learning_starts is not None:
        cfg.sac.learning_starts = args.learning_starts
    if not args.resume:
        cfg.eval_episodes = args.final_eval_episodes
    if args.dry_run:
        from dataclasses import asdict

        from lgrl.cli._dry_run import print_config

        cfg.check()
        return print_config(asdict(cfg), args.json)
    generate = not args.resume and args.llm != "replay"
    if generate:
        RunDir(out).check_start(False, args.overwrite)  # before the LLM's code goes into it
        _generate_code(args, cfg, out)
    # Once the code is written, the folder holds it and was found fit for a start just before.
    trainer = ExplorllmTrainer(cfg, out, resume=args.resume, overwrite=args.overwrite or generate)
    try:
        result = trainer.train()
    finally:
        trainer.close()
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"{cfg.task} ({cfg.layout}) ExploRLLM epsilon={cfg.epsilon}: success "
            f"{result['success_rate']:.2f}, low-level error rate "
            f"{result['low_level_error_rate']:.2f} (code policy alone "
            f"{result['code_policy']['success_rate']:.2f}; held-out "
            f"{result['heldout']['success_rate']:.2f}) after {result['steps']} steps"
        )
        print(f"plot: {out / 'plots' / 'success.png'}")
    return 0


def _generate_code(args: argparse.Namespace, cfg: ExplorllmConfig, out: Path) -> None:
    """Ask the LLM for the code policy once, into OUT/code/; the run then uses those files."""
    import sys

    from lgrl.cli.plan import build_chat
    from lgrl.errors import InvalidOptionError
    from lgrl.explorllm.generate import CodeGenerator

    if args.high_level is not None or args.low_level is not None:
        raise InvalidOptionError("--high-level/--low-level are files; an LLM writes its own")
    chat, model = build_chat(args)
    generator = CodeGenerator(
        chat, model=model, crop_width_m=2 * cfg.crop_radius, deadline_s=args.deadline
    )
    high, lows = generator.generate_files(
        TABLETOP_TASKS[cfg.task].code_instruction, args.code_candidates, out / "code", args.started
    )
    cfg.high_level, cfg.low_level = str(high), [str(p) for p in lows]
    stats = chat.stats
    print(
        f"code policy: {1 + len(lows)} LLM answers in {out / 'code'} ({stats.summary()})",
        file=sys.stderr,
    )


def add_eval_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("ExploRLLM tasks (" + ", ".join(EXPLORLLM_TASKS) + ")")
    g.add_argument("--layout", choices=("NO", "AO"), default=None, help="default: the run's, NO")
    g.add_argument(
        "--split",
        choices=("train", "heldout"),
        default=None,
        help="letters and colours: the training ones or the held-out ones (default: the run's)",
    )


def evaluate(args: argparse.Namespace) -> int:
    """``lgrl eval TASK --policy code|cap|RUN_DIR`` on a tabletop task."""
    from lgrl.errors import InvalidOptionError
    from lgrl.explorllm.train import evaluate_policy

    if args.policy == "base":
        raise InvalidOptionError(
            f"{args.task} has no LGRL base policy: use --policy code or cap (the code policy "
            "alone, closed or open loop) or a run directory"
        )
    for flag, value in (("--alternative", args.alternative), ("--plan", args.plan),
                        ("--video", args.video), ("--episode-steps", args.episode_steps)):  # fmt: skip
        if value:
            raise InvalidOptionError(f"{flag} goes with the LGRL tasks, not {args.task}")

    summary = evaluate_policy(
        args.task, args.policy, args.episodes, args.seed, args.layout, args.split
    )
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"{args.task} ({summary['layout']}, {summary['split']}) {args.policy}: success "
            f"{summary['success_rate']:.2f}, low-level error rate "
            f"{summary['low_level_error_rate']:.2f} over {int(summary['episodes'])} episodes"
        )
    return 0
