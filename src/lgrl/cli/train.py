"""``lgrl train``: train an LGRL agent (a residual TD3, PPO or SAC over the plan's base policy), a
baseline, or ExploRLLM on its tabletop."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Literal, cast

from lgrl.algorithms import ALGORITHMS
from lgrl.cli import _explorllm
from lgrl.cli._args import at_least, non_negative_int, output_dir, positive_float_at_most, seed
from lgrl.cli._dry_run import print_config
from lgrl.cli._explorllm import add_train_options
from lgrl.cli.main import METHOD_NAMES
from lgrl.cli.plan import add_llm_options, add_plan_set_option
from lgrl.planning.plan_sets import DEFAULT_PLAN_SET
from lgrl.train.bounds import LEAST_COUNTS, MOST_RATIOS
from lgrl.train.methods import METHODS

if TYPE_CHECKING:
    from lgrl.train.config import TrainConfig
    from lgrl.train.rundir import RunDir


def count(field: str) -> Callable[[str], int]:
    """The argparse type of the option that sets ``TrainConfig.<field>``: its least value is the
    library's (:data:`LEAST_COUNTS`)."""
    return at_least(LEAST_COUNTS[field])


def register(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], common: argparse.ArgumentParser
) -> None:
    p = sub.add_parser(
        "train",
        parents=[common],
        usage="%(prog)s TASK [options]",
        help="train an LGRL agent (or a baseline) on a task",
        description="Train a residual TD3/PPO/SAC agent over the LLM plan's base policy (lgrl), "
        "or a baseline alone (sparse, dense, text2reward, rlpd), into a run directory: config, "
        "plan, metrics, checkpoints, plots, video.",
        epilog=METHOD_NAMES,
    )
    p.add_argument("task", metavar="TASK", help="task id (see 'lgrl tasks')")
    p.add_argument(
        "--method",
        choices=(*METHODS, "explorllm"),
        default="lgrl",
        metavar="METHOD",
        help=", ".join((*METHODS, "explorllm")),
    )
    p.add_argument(
        "--algo",
        choices=tuple(ALGORITHMS),
        default=None,
        help="learner (default: "
        + "".join(f"{m.name} {m.algos[0]}, " for m in METHODS.values() if m.algos[0] != "td3")
        + "else td3)",
    )
    p.add_argument(
        "--steps",
        type=count("total_steps"),
        default=None,
        help="env steps (default: 15000; explorllm 45000)",
    )
    p.add_argument("--seed", type=seed, default=0, help="run seed")
    p.add_argument("--num-envs", type=count("num_envs"), default=2, help="parallel envs")
    p.add_argument("--backend", choices=("cpu", "gpu"), default="cpu", help="simulator backend")
    p.add_argument(
        "--episode-steps",
        type=count("episode_steps"),
        default=None,
        help="episode length (default: the task's)",
    )
    p.add_argument(
        "--plan", default=None, metavar="FILE", help="plan JSON (default: from --plan-set)"
    )
    add_plan_set_option(p)
    p.add_argument(
        "--eval-every", type=count("eval_every"), default=2_500, help="env steps between evals"
    )
    p.add_argument(
        "--eval-episodes", type=count("eval_episodes"), default=20, help="episodes per eval"
    )
    p.add_argument(
        "--final-eval-episodes",
        type=count("final_eval_episodes"),
        default=50,
        help="episodes of the last eval",
    )
    p.add_argument(
        "--checkpoint-every",
        type=count("checkpoint_every"),
        default=2_500,
        help="env steps between checkpoints",
    )
    p.add_argument(
        "--video-episodes", type=count("video_episodes"), default=1, help="episodes in the video"
    )
    p.add_argument("--save-buffer", action="store_true", help="checkpoint the replay buffer too")
    p.add_argument(
        "--out",
        type=output_dir,
        default=None,
        help="run directory (default: runs/TASK-ALGO-sSEED)",
    )
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument(
        "--overwrite", action="store_true", help="replace the run in --out (its files only)"
    )
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument(
        "--dry-run", action="store_true", help="print the resolved config and exit (no training)"
    )
    learner = p.add_argument_group("learner")
    learner.add_argument(
        "--gamma",
        type=float,
        default=None,
        help="discount (default: the task's, else its learner's)",
    )
    learner.add_argument(
        "--utd",
        type=positive_float_at_most(MOST_RATIOS["utd_ratio"]),
        default=None,
        help="critic updates per transition (default: 1; rlpd 4)",
    )
    learner.add_argument(
        "--learning-starts",
        type=non_negative_int,
        default=None,
        help="td3/sac: transitions before updates (default: own)",
    )
    learner.add_argument(
        "--normalize-obs",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="normalise observations (default: ppo only)",
    )
    lgrl = p.add_argument_group("LGRL (--method lgrl)")
    lgrl.add_argument(
        "--residual",
        dest="residual_mode",
        choices=("goal", "action"),  # lgrl.residual.config.RESIDUAL_MODES (torch-free here)
        default=None,
        help="correct the base's goal or action (default: goal)",
    )
    lgrl.add_argument(
        "--selector-rule",
        choices=("outcomes", "paper"),
        default=None,
        metavar="RULE",
        help="outcomes or paper (eq. 6-8) (default: outcomes)",
    )
    baselines = p.add_argument_group("baselines")
    baselines.add_argument(
        "--demos",
        default=None,
        metavar="FILE",
        help="rlpd: from 'lgrl demos' (default: none)",
    )
    baselines.add_argument(
        "--reward-file",
        default=None,
        metavar="FILE",
        help="text2reward: code (default: the shipped one)",
    )
    add_train_options(p)
    add_llm_options(
        p.add_argument_group("LLM (--method explorllm: who writes the code policy)"),
        "replay: shipped code; openai, local: ask (default: replay)",
        "writing code",
    )
    p.set_defaults(func=run, run_defaults={dest: p.get_default(dest) for dest in RUN_SETTINGS})


#: The options that make a run what it is, by the ``TrainConfig`` field each sets. A resume goes
#: on with the run's own (its config.json): one given with another value is refused, not dropped.
RUN_SETTINGS = {
    "method": "method", "algo": "algo", "seed": "seed", "num_envs": "num_envs",
    "backend": "backend", "episode_steps": "episode_steps", "plan": "plan",
    "plan_set": "plan_set", "eval_every": "eval_every", "eval_episodes": "eval_episodes",
    "final_eval_episodes": "final_eval_episodes", "checkpoint_every": "checkpoint_every",
    "save_buffer": "save_buffer", "video_episodes": "video_episodes", "gamma": "discount",
    "utd": "utd_ratio", "demos": "demos", "reward_file": "reward_file",
    "normalize_obs": "normalize_obs", "residual_mode": "residual_mode",
}  # fmt: skip


def _refuse_a_finished_run(run_dir: RunDir, total_steps: int) -> None:
    """A resume of a run that has reached its budget would only evaluate it again (and add a
    second final row to its metrics): refused, with the way to train it further."""
    from lgrl.errors import InvalidOptionError

    if not run_dir.result.exists():
        return
    finished = run_dir.read_json(run_dir.result)
    done = finished.get("steps") if isinstance(finished, dict) else None
    if isinstance(done, int) and total_steps <= done:
        raise InvalidOptionError(
            f"{run_dir.root} finished at env step {done}; give --steps above {done} to train "
            "it further"
        )


def check_resume_options(args: argparse.Namespace, config: TrainConfig, out: Path) -> None:
    """Refuse an option given to ``--resume`` that would change the run (see RUN_SETTINGS)."""
    from lgrl.errors import InvalidOptionError

    settings = {dest: getattr(config, field) for dest, field in RUN_SETTINGS.items()}
    if args.learning_starts is not None:  # the learner's own section holds it
        settings["learning_starts"] = getattr(config.algo_config(), "learning_starts", None)
    settings["selector_rule"] = config.selector.rule
    for dest, own in settings.items():
        given = getattr(args, dest)
        if given != args.run_defaults.get(dest) and given != own:
            flag = "--" + dest.replace("_", "-")
            raise InvalidOptionError(
                f"{out} was trained with {flag} {own}; --resume goes on with the run's own "
                f"settings: drop {flag} {given}, or train a new run into another --out"
            )


def run(args: argparse.Namespace) -> int:
    from lgrl.errors import InvalidOptionError
    from lgrl.train.config import TrainConfig
    from lgrl.train.methods import get_method
    from lgrl.train.rundir import RunDir
    from lgrl.train.trainer import Trainer, read_run_config

    if args.resume and args.overwrite:
        raise InvalidOptionError(
            "--resume goes on with the run in --out, --overwrite replaces it: give one of them"
        )
    _explorllm.check_method_fits_task(args)
    if args.method == "explorllm":
        return _explorllm.train(args)
    method = get_method(args.method)
    algo = cast(Literal["td3", "ppo", "sac"], args.algo or method.algos[0])
    name = algo if method.residual else f"{args.method}-{algo}"
    out = Path(args.out or f"runs/{args.task}-{name}-s{args.seed}")
    run_dir = RunDir(out)
    if args.resume:
        config = read_run_config(run_dir)
        if config.task != args.task:
            raise InvalidOptionError(f"{out} is a {config.task} run, not {args.task}")
        check_resume_options(args, config, out)
        if args.steps is not None:
            config.total_steps = args.steps
        _refuse_a_finished_run(run_dir, config.total_steps)
    else:
        config = TrainConfig(
            task=args.task,
            method=args.method,
            algo=algo,
            total_steps=args.steps if args.steps is not None else 15_000,
            num_envs=args.num_envs,
            backend=args.backend,
            seed=args.seed,
            episode_steps=args.episode_steps,
            plan=args.plan,
            plan_set=args.plan_set or DEFAULT_PLAN_SET,
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
            final_eval_episodes=args.final_eval_episodes,
            checkpoint_every=args.checkpoint_every,
            save_buffer=args.save_buffer,
            video_episodes=args.video_episodes,
            discount=args.gamma,
            utd_ratio=args.utd,
            demos=args.demos,
            reward_file=args.reward_file,
            normalize_obs=args.normalize_obs,
            residual_mode=args.residual_mode,
            task_modules=[
                str(Path(m).resolve()) if m.endswith(".py") else m for m in args.task_module
            ],
        )
        if args.learning_starts is not None:
            if not ALGORITHMS[algo].off_policy:
                raise InvalidOptionError(
                    f"--learning-starts delays an off-policy learner's first update; {algo} "
                    "has none: drop it or choose --algo td3 or sac"
                )
            config.td3.learning_starts = args.learning_starts
            config.sac.learning_starts = args.learning_starts
        if args.selector_rule is not None:
            import dataclasses

            config.selector = dataclasses.replace(config.selector, rule=args.selector_rule)
    if args.dry_run:
        return _print_resolved(config, args.json)
    result = Trainer(config, run_dir, resume=args.resume, overwrite=args.overwrite).run()
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        label = get_method(config.method).run_label(config.algo)
        print(
            f"{config.task} {label}: evaluation success {result.success_rate:.2f} "
            f"(LLM-only {result.llm_only_success:.2f}) after {result.steps} env steps"
        )
        print(f"plot: {result.plot}")
    return 0


def _print_resolved(config: TrainConfig, as_json: bool) -> int:
    """``--dry-run``: the config the trainer would save as ``config.json``, nothing trained, with
    the settings of the learner that runs only (a TD3 run's ``ppo`` and ``sac`` sections are
    left out: they change nothing; a saved config without them reads back the same)."""
    from lgrl.envs.registry import load_task_module
    from lgrl.train.trainer import check_run_files, validate

    for source in config.task_modules:
        load_task_module(source)
    validate(config)
    check_run_files(config)
    resolved = config.resolved().to_dict()
    for unused in set(ALGORITHMS) - {config.algo}:
        resolved.pop(unused, None)
    return print_config(resolved, as_json)
