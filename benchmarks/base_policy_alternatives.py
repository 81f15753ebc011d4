"""How well does the LLM-only base policy do with each combination of a plan's alternatives?

For TASK's plan (``--plan-set``), evaluates the base policy (zero residual) with alternatives drawn
uniformly (the LLM-only baseline) and then with every combination of alternatives pinned (what the
affordance selector can reach at best), ``--episodes`` episodes each, and prints the success of
each. A measurement, not a test: it asserts nothing.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/base_policy_alternatives.py PutBoxInCupboard-v1
"""

from __future__ import annotations

import argparse
import itertools

from lgrl.envs.registry import get_adapter
from lgrl.planning.plan_sets import DEFAULT_PLAN_SET, PLAN_SETS
from lgrl.planning.store import load_plan, plan_source
from lgrl.train.evaluate import evaluate, make_eval_env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("task")
    parser.add_argument("--plan-set", choices=list(PLAN_SETS), default=DEFAULT_PLAN_SET)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1000)
    args = parser.parse_args()
    plan = load_plan(plan_source(args.task, None, args.plan_set), expected_task=args.task)
    profile = get_adapter(args.task).profile()
    counts = [len(step.alternatives) for step in plan.primitives]
    with make_eval_env(args.task, plan, profile.episode_steps, profile.residual, None) as env:
        uniform = evaluate(env, None, args.episodes, seed=args.seed)
        print(f"{args.task} ({args.plan_set} plans), {args.episodes} episodes each")
        print(f"  uniform draws (LLM-only): success {uniform.success_rate:.2f}")
        for combination in itertools.product(*(range(m) for m in counts)):
            env.fixed_alternatives = dict(enumerate(combination))
            pinned = evaluate(env, None, args.episodes, seed=args.seed)
            names = "; ".join(
                f"{step.signature()}: {step.alternatives[i].description!r}"
                for step, i in zip(plan.primitives, combination, strict=True)
            )
            print(f"  pinned {list(combination)} ({names}): success {pinned.success_rate:.2f}")


if __name__ == "__main__":
    main()
