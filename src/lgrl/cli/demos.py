"""``lgrl demos``: make motion-planning demonstrations for RLPD, stored as a checked ``.npz``."""

from __future__ import annotations

import argparse
from pathlib import Path

from lgrl.cli._args import (
    add_overwrite_option,
    check_overwrite,
    output_file_ending,
    positive_int,
    seed,
)
from lgrl.errors import InvalidOptionError


def register(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], common: argparse.ArgumentParser
) -> None:
    p = sub.add_parser(
        "demos",
        parents=[common],
        help="make successful demonstrations (for RLPD) with ManiSkill's motion planners",
        description="Make N successful demonstrations of TASK: ManiSkill's motion-planning "
        "solution plans each seeded episode in joint space, ManiSkill's converter turns it into "
        "normalised pd_ee_delta_pose actions, and the project's env replays them from the same "
        "seed and records what the agents see (state obs, sparse and dense reward). Only "
        "episodes whose replay succeeds are kept; seeds S, S+1, ... are tried until N are. "
        "Tasks with a solution: PickCube-v1, StackCube-v1, PegInsertionSide-v1.",
    )
    p.add_argument("task", help="task id (see 'lgrl tasks')")
    p.add_argument(
        "--n", type=positive_int, required=True, metavar="N", help="demonstrations to keep"
    )
    p.add_argument("--seed", type=seed, default=0, help="first episode seed")
    p.add_argument(
        "--out",
        type=output_file_ending(".npz"),
        metavar="FILE",
        help="output .npz (default: demos/TASK-nN-sS.npz)",
    )
    add_overwrite_option(p)
    p.add_argument(
        "--max-attempts",
        type=positive_int,
        metavar="N",
        help="seeds to try at most before giving up (default: 4 times --n, plus 10)",
    )
    p.add_argument(
        "--max-steps",
        type=positive_int,
        metavar="N",
        help="keep only demos of at most N control steps: the episode length of the runs they "
        "are for (default: any length)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.max_attempts is not None and args.max_attempts < args.n:
        raise InvalidOptionError(
            f"--max-attempts ({args.max_attempts}) must be at least --n ({args.n})"
        )
    from tqdm import tqdm

    from lgrl.demos.generate import Attempt, DemoGenerationError, generate_demos, solver_for
    from lgrl.demos.storage import save_demos

    solver_for(args.task)  # a one-line error before any env is built
    out = args.out or Path("demos") / f"{args.task}-n{args.n}-s{args.seed}.npz"
    check_overwrite(out, args.overwrite)
    with tqdm(total=args.n, desc=f"{args.task} demos", unit="demo") as bar:
        attempted = 0

        def progress(attempt: Attempt) -> None:
            nonlocal attempted
            attempted += 1
            bar.set_postfix(attempted=attempted, refresh=False)
            bar.update(attempt.outcome == "kept")

        result = generate_demos(
            args.task, args.n, args.seed, args.max_attempts, progress, fits=args.max_steps
        )
    if result.demos is None or result.kept < args.n:
        failed = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in result.failures.items())
        raise DemoGenerationError(
            f"kept {result.kept} of {args.n} requested demos of {args.task} in "
            f"{result.attempted} attempts ({failed}); nothing written: raise --max-attempts"
            + (" or --max-steps" if args.max_steps is not None else "")
        )
    path = save_demos(out, result.demos)
    per_demo = result.seconds / result.attempted
    print(
        f"{args.task}: kept {result.kept}/{result.attempted} attempted demos "
        f"({len(result.demos)} transitions, {per_demo:.1f} s per attempt) -> {path}"
    )
    return 0
