"""``lgrl train``: train an LGRL agent (residual TD3 or PPO over the plan's base policy)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], common: argparse.ArgumentParser
) -> None:
    p = sub.add_parser(
        "train",
        parents=[common],
        help="train an LGRL agent on a task",
        description="Train a residual TD3/PPO agent over the LLM plan's base policy. The run "
        "directory receives config, plan, metrics (CSV + TensorBoard), checkpoints, plots and a video.",
    )
    p.add_argument("task", help="task id (see 'lgrl tasks')")
    p.add_argument("--algo", choices=("td3", "ppo"), default="td3")
    p.add_argument(
        "--steps",
        type=int,
        default=None,
        help="env steps to train (default: 15000; with --resume: the run's own, or a new total)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--num-envs", type=int, default=2, help="parallel envs (CPU: worker processes)")
    p.add_argument("--backend", choices=("cpu", "gpu"), default="cpu")
    p.add_argument(
        "--episode-steps", type=int, default=None, help="default: the task profile's length"
    )
    p.add_argument("--plan", default=None, help="plan JSON (default: the task's shipped plan)")
    p.add_argument("--eval-every", type=int, default=2_500)
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--final-eval-episodes", type=int, default=50)
    p.add_argument("--checkpoint-every", type=int, default=2_500)
    p.add_argument(
        "--learning-starts", type=int, default=None, help="TD3: env steps before updates"
    )
    p.add_argument(
        "--gamma",
        type=float,
        default=None,
        help="discount (default: the task profile's, else TD3 0.95 / PPO 0.99)",
    )
    p.add_argument("--save-buffer", action="store_true", help="checkpoint the replay buffer too")
    p.add_argument("--video-episodes", type=int, default=1)
    p.add_argument("--out", default=None, help="run directory (default: runs/TASK-ALGO-sSEED)")
    p.add_argument(
        "--resume", action="store_true", help="continue the run in --out from its checkpoint"
    )
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lgrl.errors import InvalidOptionError
    from lgrl.train.config import TrainConfig, config_from_dict
    from lgrl.train.rundir import RunDir
    from lgrl.train.trainer import Trainer

    out = Path(args.out or f"runs/{args.task}-{args.algo}-s{args.seed}")
    run_dir = RunDir(out)
    if args.resume:
        config = config_from_dict(run_dir.read_json(run_dir.config))
        if config.task != args.task:
            raise InvalidOptionError(f"{out} is a {config.task} run, not {args.task}")
        if args.steps is not None:
            config.total_steps = args.steps
    else:
        config = TrainConfig(
            task=args.task,
            algo=args.algo,
            total_steps=args.steps if args.steps is not None else 15_000,
            num_envs=args.num_envs,
            backend=args.backend,
            seed=args.seed,
            episode_steps=args.episode_steps,
            plan=args.plan,
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
            final_eval_episodes=args.final_eval_episodes,
            checkpoint_every=args.checkpoint_every,
            save_buffer=args.save_buffer,
            video_episodes=args.video_episodes,
            discount=args.gamma,
            task_modules=[
                str(Path(m).resolve()) if m.endswith(".py") else m for m in args.task_module
            ],
        )
        if args.learning_starts is not None:
            config.td3.learning_starts = args.learning_starts
    result = Trainer(config, run_dir, resume=args.resume).run()
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        print(
            f"{config.task} LGRL-{config.algo.upper()}: evaluation success {result.success_rate:.2f} "
            f"(LLM-only {result.llm_only_success:.2f}) after {result.steps} env steps"
        )
        print(f"plot: {result.plot}")
    return 0
