"""``lgrl eval``: evaluate the LLM-only base policy or a trained run."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lgrl.cli import _explorllm
from lgrl.cli._args import output_dir, output_file_or_stdout, positive_int, seed
from lgrl.cli._explorllm import add_eval_options
from lgrl.cli.plan import add_plan_set_option

if TYPE_CHECKING:  # torch loads only when a command runs, not for --help
    from lgrl.planning.plan import Plan
    from lgrl.rl.base import Agent
    from lgrl.rollout import RolloutResult
    from lgrl.train.config import TrainConfig

#: Builds a run's agent once the env's observation size is known.
AgentFactory = Callable[[int], "Agent"]


def register(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], common: argparse.ArgumentParser
) -> None:
    p = sub.add_parser(
        "eval",
        parents=[common],
        help="evaluate the LLM-only policy ('base') or a trained run directory",
        description="Deterministic evaluation. --policy base runs the plan's base policy with zero "
        "residual (the LLM-only baseline), drawing each primitive's alternative uniformly. "
        "--policy RUN_DIR loads a run's last checkpoint; its alternatives follow the evaluation "
        "rule: uniform draws (as LLM-only) until every alternative of a primitive has ended "
        "eval_min_episodes training episodes (the run's selector config, default 20), then the "
        "critic's highest-valued alternative among those whose recent training success is within "
        "eval_margin (default 0.1) of the best one. So an untrained critic cannot make evaluation "
        "choose worse than the base policy, and a trained one never picks an alternative that "
        "training showed to fail. --json reports success per chosen alternative.",
    )
    p.add_argument("task", help="task id (see 'lgrl tasks')")
    p.add_argument(
        "--policy",
        required=True,
        help="'base' or a run directory from 'lgrl train'; on the ExploRLLM tasks 'code' (the "
        "LLM code policy alone, closed loop: it retries within the task's step limit), 'cap' (the "
        "same code run open loop, as a Code-as-Policies program: one pick and one place per "
        "commanded move) or a run directory",
    )
    p.add_argument("--episodes", type=positive_int, default=50, help="episodes to run")
    p.add_argument("--seed", type=seed, default=0, help="first episode seed")
    p.add_argument(
        "--episode-steps",
        type=positive_int,
        default=None,
        help="default: the run's, else the reference's",
    )
    p.add_argument(
        "--plan",
        default=None,
        metavar="FILE",
        help="plan JSON for --policy base (default: the task's plan in --plan-set)",
    )
    add_plan_set_option(p)
    p.add_argument(
        "--alternative",
        action="append",
        default=[],
        metavar="J:I",
        help="primitive J always takes its alternative I (0-based; repeatable), e.g. 0:1 for the "
        "second grasp of the first primitive; default: uniform (base) or the critic's argmax (run)",
    )
    p.add_argument(
        "--video",
        type=output_dir,
        default=None,
        metavar="DIR",
        help="also write mp4s into DIR: the first episode, or see --video-episodes/--video-failures",
    )
    p.add_argument(
        "--video-episodes",
        type=positive_int,
        default=1,
        metavar="N",
        help="with --video: this many episodes, one mp4 each (default 1)",
    )
    p.add_argument(
        "--video-failures",
        action="store_true",
        help="with --video: only failed episodes (up to --video-episodes of the --episodes, "
        "rendered again from the same seed)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--per-episode",
        type=output_file_or_stdout,
        nargs="?",
        const="-",
        default=None,
        metavar="FILE",
        help="also write one JSON line per episode to FILE (default: stdout, before the summary): "
        "its index after the reset --seed, success, length, return, the alternative each primitive "
        "took, the primitive and phase it ended in, whether it failed with the arm stalled "
        "(the TCP still over the last steps of an unfinished plan: lgrl.rollout.STALL_STEPS), and "
        "its steps whose end-effector target the arm's IK could not reach",
    )
    add_eval_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lgrl.envs.registry import get_adapter
    from lgrl.errors import InvalidOptionError
    from lgrl.planning.store import load_plan
    from lgrl.planning.store import plan_source as shipped_source
    from lgrl.train.evaluate import attach_agent, evaluate, make_eval_env
    from lgrl.train.methods import get_method

    if not args.video and (args.video_failures or args.video_episodes != 1):
        raise InvalidOptionError("--video-episodes and --video-failures go with --video DIR")
    if args.task in _explorllm.EXPLORLLM_TASKS:
        return _explorllm.evaluate(args)
    if args.layout is not None or args.split is not None:
        raise InvalidOptionError("--layout and --split go with the ExploRLLM tasks")
    factory: AgentFactory | None = None
    config: TrainConfig | None = None
    plan_source: str | None = args.plan
    selector_state: dict[str, Any] = {}
    if args.policy != "base":
        if args.plan or args.plan_set:
            raise InvalidOptionError(
                "--plan and --plan-set go with --policy base; a run uses its own plan"
            )
        # Before the task lookup: a run reloads the task modules it was trained with.
        factory, config, plan_source, selector_state = _load_run(Path(args.policy), args.task)
    profile = get_adapter(args.task).profile()
    residual, steps = profile.residual, args.episode_steps
    if config is not None:
        residual, steps = config.residual or residual, steps or config.episode_steps
    steps = steps or profile.episode_steps
    if config is not None and factory is not None and not get_method(config.method).residual:
        return _evaluate_policy_alone(args, factory, steps)
    if plan_source is None or args.plan:
        plan_source = shipped_source(args.task, args.plan, args.plan_set or "reference")
    plan = load_plan(plan_source, expected_task=args.task)
    fixed = parse_alternatives(args.alternative, [len(p.alternatives) for p in plan.primitives])
    agent: Agent | None = None
    selector = None
    if config is not None:
        from lgrl.selector import AffordanceSelector

        selector = AffordanceSelector(
            [len(p.alternatives) for p in plan.primitives], config.selector
        )
        load_checkpoint_part(
            Path(args.policy), "selector", lambda: selector.load_state_dict(selector_state)
        )
    with make_eval_env(args.task, plan, steps, residual, None, seed=args.seed) as env:
        if factory is not None:
            agent = factory(env.obs_dim)
            attach_agent(env, agent, selector)
        env.fixed_alternatives = fixed
        result = evaluate(env, agent, args.episodes, seed=args.seed)
    write_per_episode(args, result, plan)
    summary = {"task": args.task, "policy": args.policy, "episode_steps": steps, **result.to_dict()}
    if fixed:
        summary["alternatives"] = {str(j): i for j, i in fixed.items()}
    summary["by_alternative"] = by_alternative(plan, result)

    def rendered(episodes: int) -> RolloutResult:
        with make_eval_env(
            args.task, plan, steps, residual, agent, render=True, seed=args.seed, selector=selector
        ) as env:
            env.fixed_alternatives = fixed
            return evaluate(env, agent, episodes, seed=args.seed, record_frames=True)

    return _report(args, summary, rendered)


def _evaluate_policy_alone(args: argparse.Namespace, factory: AgentFactory, steps: int) -> int:
    """A baseline's run (``--method`` other than lgrl): its policy acts on the task env alone."""
    from lgrl.envs.batched import make_env
    from lgrl.errors import InvalidOptionError
    from lgrl.train.evaluate import evaluate

    if args.alternative:
        raise InvalidOptionError(f"{args.policy} is a baseline without a plan: drop --alternative")
    with make_env(args.task, 1, max_episode_steps=steps) as env:
        agent = factory(env.obs_dim)
        result = evaluate(env, agent, args.episodes, seed=args.seed)
    write_per_episode(args, result, None)
    summary = {"task": args.task, "policy": args.policy, "episode_steps": steps, **result.to_dict()}

    def rendered(episodes: int) -> RolloutResult:
        with make_env(args.task, 1, max_episode_steps=steps, render_mode="rgb_array") as env:
            return evaluate(env, agent, episodes, seed=args.seed, record_frames=True)

    return _report(args, summary, rendered)


def _report(
    args: argparse.Namespace, summary: dict[str, Any], rendered: Callable[[int], RolloutResult]
) -> int:
    """Every policy's ending: the videos when asked (``rendered(n)`` evaluates n episodes again,
    recording frames), then the summary as JSON or as lines (per alternative when planned)."""
    if args.video:
        summary["videos"] = write_videos(args, rendered)
        summary["video"] = summary["videos"][0] if summary["videos"] else None
    if args.json:
        print(json.dumps(summary))
        return 0
    stalled, unreachable = summary.get("stalled", 0), summary.get("unreachable", 0)
    notes = []
    if stalled:
        notes.append(f"{stalled} failed with the arm stalled")
    if unreachable:
        notes.append(f"{unreachable} commanded end-effector targets out of the arm's reach")
    print(
        f"{args.task} ({args.policy}): success {summary['success_rate']:.2f} over "
        f"{summary['episodes']} episodes"
        + (f"; {'; '.join(notes)} (see --per-episode)" if notes else "")
    )
    for row in summary.get("by_alternative", []):
        print(
            f"  step {row['primitive'] + 1} {row['call']}: {row['description']!r} chosen in "
            f"{row['episodes']} episodes, success {row['success_rate']:.2f}"
        )
    return 0


def write_videos(args: argparse.Namespace, rendered: Callable[[int], RolloutResult]) -> list[str]:
    """The mp4s ``--video`` asks for: the first ``--video-episodes`` episodes, or the first of
    them that failed (``--video-failures``, among all ``--episodes``)."""
    from lgrl.report.video import write_mp4

    count = min(args.video_episodes, args.episodes)
    result = rendered(args.episodes if args.video_failures else count)
    clips = [
        (k, frames)
        for k, frames in result.episode_frames()
        if not (args.video_failures and result.successes[k])
    ][:count]
    single = count == 1 and not args.video_failures
    names = [f"{args.task}-eval.mp4" if single else f"{args.task}-eval-e{k}.mp4" for k, _ in clips]
    return [
        str(write_mp4(frames, Path(args.video) / name))
        for (_, frames), name in zip(clips, names, strict=True)
    ]


def episode_lines(result: RolloutResult, plan: Plan | None, seed: int) -> list[dict[str, Any]]:
    """One record per episode, in the order they ended (what ``--per-episode`` writes)."""
    from lgrl.primitives.base import Phase

    lines = []
    for k in range(result.episodes):
        line: dict[str, Any] = {
            "episode": k,
            "reset_seed": seed,
            "success": result.successes[k],
            "length": result.lengths[k],
            "return": round(result.returns[k], 4),
            "stalled": result.stalled[k],
            "unreachable_steps": result.unreachable_steps[k],
        }
        if plan is not None and result.choices:
            line["chosen"] = list(result.choices[k])
        if plan is not None and result.ended_in:
            primitive, phase = result.ended_in[k]
            finished = primitive >= len(plan.primitives)
            line["ended_in"] = (
                {"plan": "finished"}
                if finished
                else {
                    "primitive": primitive,
                    "call": plan.primitives[primitive].signature(),
                    "phase": Phase(phase).name,
                }
            )
        lines.append(line)
    return lines


def write_per_episode(args: argparse.Namespace, result: RolloutResult, plan: Plan | None) -> None:
    """``--per-episode``: JSON lines to the file (atomically) or to stdout."""
    if args.per_episode is None:
        return
    text = "".join(json.dumps(line) + "\n" for line in episode_lines(result, plan, args.seed))
    if args.per_episode == "-":
        print(text, end="")
        return
    from lgrl.fileio import atomic_write_text

    atomic_write_text(Path(args.per_episode), text)


def by_alternative(plan: Plan, result: RolloutResult) -> list[dict[str, Any]]:
    """Success per chosen alternative, for every primitive that has more than one."""
    rows = []
    for j, step in enumerate(plan.primitives):
        if len(step.alternatives) < 2 or not result.choices:
            continue
        for i, (episodes, rate) in result.by_alternative(j).items():
            rows.append(
                {
                    "primitive": j,
                    "call": step.signature(),
                    "alternative": i,
                    "description": step.alternatives[i].description,
                    "episodes": episodes,
                    "success_rate": rate,
                }
            )
    return rows


def parse_alternatives(specs: list[str], num_alternatives: list[int]) -> dict[int, int]:
    """``["0:1"]`` -> ``{0: 1}``, checked against the plan's primitives and their alternatives."""
    from lgrl.errors import InvalidOptionError

    fixed: dict[int, int] = {}
    for spec in specs:
        primitive, sep, alternative = spec.partition(":")
        if not sep or not primitive.isdigit() or not alternative.isdigit():
            raise InvalidOptionError(f"--alternative {spec!r}: expected J:I, e.g. 0:1")
        j, i = int(primitive), int(alternative)
        if j >= len(num_alternatives):
            raise InvalidOptionError(
                f"--alternative {spec}: the plan has primitives 0..{len(num_alternatives) - 1}"
            )
        if i >= num_alternatives[j]:
            raise InvalidOptionError(
                f"--alternative {spec}: primitive {j} has alternatives 0..{num_alternatives[j] - 1}"
            )
        fixed[j] = i
    return fixed


def load_checkpoint_part(root: Path, part: str, load: Callable[[], None]) -> None:
    """Run ``load`` (a checkpoint's learner or selector going into the objects its config.json
    builds); a checkpoint that does not fit them is a one-line error, not a traceback."""
    from lgrl.train.rundir import RunDir, RunDirError

    try:
        load()
    except (ValueError, KeyError, TypeError, RuntimeError) as err:
        detail = (str(err).splitlines() or [""])[0]
        raise RunDirError(
            f"{RunDir(root).checkpoint}: its {part} does not fit the run its config.json "
            f"describes ({type(err).__name__}: {detail}); re-train the run"
        ) from None


def _load_run(root: Path, task: str) -> tuple[AgentFactory, TrainConfig, str, dict[str, Any]]:
    """(agent factory taking obs_dim, config, plan path, selector state) of a run directory;
    one-line errors."""
    import torch

    from lgrl.envs.registry import get_adapter
    from lgrl.errors import InvalidOptionError
    from lgrl.train.methods import get_method
    from lgrl.train.rundir import RunDir, RunDirError
    from lgrl.train.trainer import build_agent, read_run_config

    run_dir = RunDir(root)
    if not root.is_dir():
        what = "is a file, not a run directory" if root.exists() else "no such run directory"
        raise RunDirError(f"--policy {root}: {what} (use 'base' or a directory from 'lgrl train')")
    data = run_dir.read_json(run_dir.config)
    if isinstance(data, dict) and data.get("method") == "explorllm":
        raise InvalidOptionError(
            f"{root} is an ExploRLLM run of {data.get('task')}, not an LGRL or baseline run of "
            f"{task}"
        )
    config = read_run_config(run_dir)
    if config.task != task:
        raise InvalidOptionError(f"run {root} was trained on {config.task}, not {task}")
    checkpoint = run_dir.load_checkpoint()
    if get_method(config.method).residual and not run_dir.plan.exists():  # a baseline reads none
        raise RunDirError(f"{root} is not a run directory: plan.json is missing")

    def factory(obs_dim: int) -> Agent:
        action_dim = get_adapter(config.task).robot.action_dim
        agent = build_agent(config, obs_dim, action_dim, torch.device("cpu"))
        load_checkpoint_part(root, "learner", lambda: agent.load_state_dict(checkpoint["agent"]))
        return agent

    return factory, config, str(run_dir.plan), checkpoint["selector"]
