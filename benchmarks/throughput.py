"""Training throughput of lgrl's TD3 against Stable-Baselines3's TD3, side by side in one run.

Run it from the repository root (SB3 is the benchmark-only extra: ``pip install -e '.[bench]'``)::

    .venv/bin/python benchmarks/throughput.py                 # default: 2000 timed env steps per row
    .venv/bin/python benchmarks/throughput.py --steps 500     # quick check
    .venv/bin/python benchmarks/throughput.py --json          # one JSON object on stdout

What it measures, all on PickCube-v1 (``obs_mode="state"``, ``pd_ee_delta_pose``, sparse reward,
ManiSkill's 50-step episodes unless ``--episode-steps``), with ``--num-envs`` CPU workers (default 2)
and the same ``torch.set_num_threads`` value (``--threads``, default 1) for every row:

1. ``sim-only``       ``lgrl.envs.batched.make_env`` stepped with uniform random actions.
2. ``update-only``    ``TD3Agent`` gradient steps on a pre-filled replay buffer (no env); at an
                      update-to-data ratio (UTD) of 1 there is one gradient step per env step, so
                      updates/s is the env-steps/s training could reach if the simulator were free.
3. ``ours TD3``       ``TD3Agent`` acting, observing and updating on the plain batched env, the loop
                      of ``lgrl.train.trainer`` without the residual layer.
4. ``ours LGRL-TD3``  the same loop through ``ResidualEnv(make_env(...), load_plan(task))``, the
                      critic scoring affordances (``value_fn = agent.value``) as in training.
5. ``SB3 TD3``        ``stable_baselines3.TD3`` on ManiSkill's ``CPUGymWrapper`` in a
                      ``SubprocVecEnv`` with the same number of workers.

Two context rows show where SB3's time goes: ``SB3 sim-only`` (its vec env stepped with random
actions) and ``SB3 update-only`` (``model.train(gradient_steps=num_envs)`` calls, as ``learn`` makes
them, on the buffer its training row filled).

Every learning row uses networks (256, 256), batch 256, UTD 1 (ours: ``utd_ratio=1``, one critic
update per transition; SB3: ``train_freq=1, gradient_steps=num_envs``), policy delay 2 and a small
``learning_starts`` (256). Each row has its own env workers, is warmed up (``--warmup`` env steps,
past ``learning_starts``, so the timed window is all training) and then timed over ``--steps`` env
steps (summed over envs). The timed steps are split into ``--rounds`` rounds that run every row in
turn (the order rotating), so a change in machine load touches all rows alike; the table gives each
row's total steps / total wall time and the range of its per-round figures, and the two ratios
(ours / SB3, LGRL overhead) are reported as the median of their per-round values (8 rounds by
default) beside the whole-run figure. Worker processes use
one torch thread each in both stacks (lgrl's workers set it; the SB3 worker factory here does too).

It then prints ours / SB3, the limit the training loop works against (the smaller of sim-only and
update-only, and also the serial bound 1 / (1/sim + 1/update) of a loop that does not overlap
simulation with learning) with the fraction of it reached, and LGRL's overhead in wall time per env
step over plain TD3. The figures are wall-clock measurements and noisy (other processes on the
machine count): the script reports what it sees and asserts nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from importlib import metadata

import numpy as np
import torch

from lgrl.envs.batched import BatchedEnv, make_env
from lgrl.planning.store import load_plan
from lgrl.residual.env import ResidualEnv
from lgrl.rl.td3 import TD3Agent, TD3Config
from lgrl.train.trainer import training_step

HIDDEN = (256, 256)
TARGET_RATIO = 1.3
TARGET_OVERHEAD = 0.15


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="PickCube-v1", help="ManiSkill task id")
    p.add_argument("--steps", type=int, default=4000, help="timed env steps per row (all envs)")
    p.add_argument(
        "--rounds", type=int, default=8, help="interleaved rounds the steps are split in"
    )
    p.add_argument("--warmup", type=int, default=512, help="untimed env steps before timing")
    p.add_argument("--num-envs", type=int, default=2, help="CPU worker processes")
    p.add_argument("--threads", type=int, default=1, help="torch.set_num_threads for every row")
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--learning-starts", type=int, default=256)
    p.add_argument("--buffer-size", type=int, default=500_000)
    p.add_argument("--episode-steps", type=int, default=None, help="default: ManiSkill's length")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--skip-sb3", action="store_true", help="leave out the SB3 rows")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = p.parse_args()
    if min(args.steps, args.rounds, args.num_envs, args.threads) < 1:
        p.error("--steps, --rounds, --num-envs and --threads must be >= 1")
    if args.warmup < args.learning_starts + args.num_envs:
        p.error("--warmup must exceed --learning-starts so the timed window is all training")
    return args


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def ceil_div(a: int, b: int) -> int:
    return -(-a // b)


# ---------------------------------------------------------------------------------------- rows


class Row:
    """One benchmark row: ``run(k)`` performs about ``k`` env steps and returns how many it did."""

    key: str
    name: str

    def warmup(self, env_steps: int) -> None:
        self.run(env_steps)

    def run(self, env_steps: int) -> int:
        raise NotImplementedError

    def extra(self) -> dict:
        """Row-specific figures over the timed rounds (called once, after them)."""
        return {}

    def close(self) -> None:
        pass


def td3_config(args: argparse.Namespace) -> TD3Config:
    return TD3Config(
        batch_size=args.batch_size,
        buffer_size=args.buffer_size,
        learning_starts=args.learning_starts,
        utd_ratio=1.0,  # one critic update per transition = per env step
        actor_warmup_updates=0,  # the actor learns from the start, as SB3's does: same compute
        hidden_sizes=HIDDEN,
        seed=args.seed,
    )


class SimOnly(Row):
    key, name = "sim_only", "sim-only (lgrl make_env)"

    def __init__(self, env: BatchedEnv, seed: int):
        self.env = env
        self.gen = torch.Generator().manual_seed(seed)
        env.reset(seed=seed)

    def run(self, env_steps: int) -> int:
        n = ceil_div(env_steps, self.env.num_envs)
        for _ in range(n):
            self.env.step(
                torch.rand(self.env.num_envs, self.env.action_dim, generator=self.gen) * 2 - 1
            )
        return n * self.env.num_envs

    def close(self) -> None:
        self.env.close()


class UpdateOnly(Row):
    key, name = "update_only", "update-only (TD3Agent)"

    def __init__(self, obs_dim: int, act_dim: int, args: argparse.Namespace):
        # learning_starts (= buffer size) above the fill: observe() adds no update credit, so each
        # update() call is exactly one critic step (TD3Agent.update does max(1, floor(credit))).
        cfg = td3_config(args)
        cfg = dataclasses.replace(cfg, learning_starts=cfg.buffer_size)
        self.agent = TD3Agent(obs_dim, act_dim, cfg)
        gen = torch.Generator().manual_seed(args.seed)
        fill = min(10_000, cfg.buffer_size - 1)
        self.agent.observe(
            torch.randn(fill, obs_dim, generator=gen),
            torch.rand(fill, act_dim, generator=gen) * 2 - 1,
            torch.randn(fill, generator=gen),
            torch.randn(fill, obs_dim, generator=gen),
            torch.zeros(fill, dtype=torch.bool),
            torch.zeros(fill, dtype=torch.bool),
        )

    def run(self, env_steps: int) -> int:
        for _ in range(env_steps):  # UTD 1: one gradient step stands for one env step
            self.agent.update()
        return env_steps


class OursTrain(Row):
    """The trainer's TD3 step (``lgrl.train.trainer.training_step``): act, step the env while
    learning, observe (final_obs as next_obs)."""

    def __init__(self, key: str, name: str, env: BatchedEnv, args: argparse.Namespace):
        self.key, self.name, self.env = key, name, env
        self.agent = TD3Agent(env.obs_dim, env.action_dim, td3_config(args))
        if isinstance(env, ResidualEnv):
            env.value_fn = self.agent.value  # the critic scores affordances, as in training
        self.obs, _ = env.reset(seed=args.seed)
        self.env_steps = 0
        self.updates_at_start = 0

    def warmup(self, env_steps: int) -> None:
        self.run(env_steps)
        assert self.agent.num_critic_updates > 0, "warm-up ended before learning started"
        self.env_steps, self.updates_at_start = 0, self.agent.num_critic_updates

    def run(self, env_steps: int) -> int:
        env, obs = self.env, self.obs
        n = ceil_div(env_steps, env.num_envs)
        for _ in range(n):
            out, _ = training_step(env, self.agent, obs, off_policy=True)  # the trainer's own step
            obs = out.obs
        self.obs = obs
        self.env_steps += n * env.num_envs
        return n * env.num_envs

    def extra(self) -> dict:
        steps = max(self.env_steps, 1)
        updates = self.agent.num_critic_updates - self.updates_at_start
        return {
            "critic_updates_per_env_step": updates / steps,
        }

    def close(self) -> None:
        self.env.close()


# ---------------------------------------------------------------------------------------- SB3


def make_sb3_env(task: str, episode_steps: int | None) -> Callable[[], object]:
    def thunk():
        import gymnasium as gym
        import mani_skill.envs  # noqa: F401  (registers the tasks in the worker)
        from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

        torch.set_num_threads(1)  # as lgrl's workers do
        kwargs = {"max_episode_steps": episode_steps} if episode_steps else {}
        env = gym.make(
            task,
            num_envs=1,
            obs_mode="state",
            control_mode="pd_ee_delta_pose",
            reward_mode="sparse",
            sim_backend="cpu",
            **kwargs,
        )
        return CPUGymWrapper(env)

    return thunk


def make_sb3_vec_env(args: argparse.Namespace):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    multi = args.num_envs > 1
    return make_vec_env(
        make_sb3_env(args.task, args.episode_steps),
        n_envs=args.num_envs,
        seed=args.seed,
        vec_env_cls=SubprocVecEnv if multi else None,  # None: DummyVecEnv
        vec_env_kwargs={"start_method": "forkserver"} if multi else None,
    )


class Sb3Sim(Row):
    key, name = "sb3_sim_only", "sim-only (SB3 vec env)"

    def __init__(self, args: argparse.Namespace):
        self.vec_env = make_sb3_vec_env(args)
        self.rng = np.random.default_rng(args.seed)
        self.vec_env.reset()

    def run(self, env_steps: int) -> int:
        n_envs, act_dim = self.vec_env.num_envs, self.vec_env.action_space.shape[0]
        n = ceil_div(env_steps, n_envs)
        for _ in range(n):
            self.vec_env.step(self.rng.uniform(-1, 1, size=(n_envs, act_dim)).astype(np.float32))
        return n * n_envs

    def close(self) -> None:
        self.vec_env.close()


class Sb3Train(Row):
    key, name = "sb3_td3", "SB3 TD3"

    def __init__(self, args: argparse.Namespace):
        from stable_baselines3 import TD3
        from stable_baselines3.common.noise import NormalActionNoise

        self.vec_env = make_sb3_vec_env(args)
        self.desc = (
            f"{type(self.vec_env).__name__}(n_envs={args.num_envs}) > Monitor > CPUGymWrapper"
        )
        act_dim = self.vec_env.action_space.shape[0]
        self.model = TD3(
            "MlpPolicy",
            self.vec_env,
            learning_rate=3e-4,
            buffer_size=args.buffer_size,
            learning_starts=args.learning_starts,
            batch_size=args.batch_size,
            tau=0.005,
            gamma=0.95,
            train_freq=(1, "step"),  # counts vec steps: num_envs transitions each
            gradient_steps=args.num_envs,
            action_noise=NormalActionNoise(np.zeros(act_dim), 0.2 * np.ones(act_dim)),
            policy_delay=2,
            target_policy_noise=0.2,
            target_noise_clip=0.5,
            policy_kwargs={"net_arch": list(HIDDEN)},
            device="cpu",
            seed=args.seed,
            verbose=0,
        )
        self.env_steps = 0
        self.updates = 0  # its own; the update-only row shares the model

    def warmup(self, env_steps: int) -> None:
        self.run(env_steps)
        assert self.model._n_updates > 0, "SB3 warm-up ended before learning started"
        self.env_steps = self.updates = 0

    def run(self, env_steps: int) -> int:
        n_envs = self.vec_env.num_envs
        before, updates_before = self.model.num_timesteps, self.model._n_updates
        # The first call resets the env; later ones continue where the last stopped.
        self.model.learn(
            total_timesteps=ceil_div(env_steps, n_envs) * n_envs, reset_num_timesteps=False
        )
        done = self.model.num_timesteps - before
        self.env_steps += done
        self.updates += self.model._n_updates - updates_before
        return done

    def extra(self) -> dict:
        return {"critic_updates_per_env_step": self.updates / max(self.env_steps, 1)}

    def close(self) -> None:
        self.vec_env.close()


class Sb3Update(Row):
    key, name = "sb3_update_only", "update-only (SB3 TD3.train)"

    def __init__(self, train_row: Sb3Train):
        self.model = train_row.model  # samples the buffer the training row fills
        self.n_envs = train_row.vec_env.num_envs
        self.batch_size = train_row.model.batch_size

    def run(self, env_steps: int) -> int:
        calls = ceil_div(env_steps, self.n_envs)
        for _ in range(calls):  # as learn() calls it: num_envs gradient steps per vec step
            self.model.train(gradient_steps=self.n_envs, batch_size=self.batch_size)
        return calls * self.n_envs


# ---------------------------------------------------------------------------------------- main


def versions() -> dict:
    def ver(dist: str) -> str:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return "not installed"

    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "mani_skill": ver("mani-skill"),
        "sapien": ver("sapien"),
        "gymnasium": ver("gymnasium"),
        "stable_baselines3": ver("stable-baselines3"),
        "cpu_count": os.cpu_count(),
        "cpus_usable": usable,
    }


def build_rows(args: argparse.Namespace) -> tuple[list[Row], str | None]:
    rows: list[Row] = []

    def make() -> BatchedEnv:
        return make_env(
            args.task, args.num_envs, reward_mode="sparse", max_episode_steps=args.episode_steps
        )

    sim_env = make()
    rows.append(SimOnly(sim_env, args.seed))
    rows.append(UpdateOnly(sim_env.obs_dim, sim_env.action_dim, args))
    rows.append(OursTrain("ours_td3", "ours TD3 (plain env)", make(), args))
    residual = ResidualEnv(make(), load_plan(args.task))
    rows.append(OursTrain("ours_lgrl_td3", "ours LGRL-TD3 (ResidualEnv)", residual, args))
    if args.skip_sb3:
        return rows, None
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        for row in rows:
            row.close()
        sys.exit("stable-baselines3 is missing: pip install -e '.[bench]', or pass --skip-sb3")
    sb3_train = Sb3Train(args)
    rows += [Sb3Sim(args), Sb3Update(sb3_train), sb3_train]
    return rows, sb3_train.desc


def main() -> None:
    args = parse_args()
    torch.set_num_threads(args.threads)
    info = versions()
    per_round = ceil_div(args.steps, args.rounds)
    log(
        f"{args.task}, {args.num_envs} workers, torch threads {args.threads}, "
        f"{args.rounds} rounds x {per_round} timed env steps per row (warm-up {args.warmup})"
    )
    rows, sb3_desc = build_rows(args)
    episode_steps = rows[0].env.max_episode_steps
    try:
        warmup_order = sorted(rows, key=lambda r: isinstance(r, Sb3Update))  # SB3 buffer first
        for row in warmup_order:
            log(f"  warm-up: {row.name}")
            row.warmup(args.warmup)
        stats = {
            row.key: {"name": row.name, "env_steps": 0, "wall_s": 0.0, "per_round": []}
            for row in rows
        }
        for rnd in range(args.rounds):
            for row in rows[rnd % len(rows) :] + rows[: rnd % len(rows)]:
                start = time.perf_counter()
                steps = row.run(per_round)
                wall = time.perf_counter() - start
                st = stats[row.key]
                st["env_steps"] += steps
                st["wall_s"] += wall
                st["per_round"].append(steps / wall)
                log(f"  round {rnd + 1}: {row.name:<30} {steps / wall:8.1f} env-steps/s")
        for row in rows:
            st = stats[row.key]
            st["steps_per_s"] = st["env_steps"] / st["wall_s"]
            st.update(row.extra())
    finally:
        for row in rows:
            row.close()

    result = {
        "task": args.task,
        "num_envs": args.num_envs,
        "torch_threads": args.threads,
        "steps": args.steps,
        "rounds": args.rounds,
        "warmup": args.warmup,
        "batch_size": args.batch_size,
        "hidden_sizes": list(HIDDEN),
        "learning_starts": args.learning_starts,
        "utd_ratio": 1,
        "episode_steps": episode_steps,
        "versions": info,
        "load_avg_1min_at_end": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "rows": stats,
        "summary": summarize(stats, sb3_desc),
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print_table(result)


def summarize(stats: dict, sb3_desc: str | None) -> dict:
    def sps(key: str) -> float:
        return stats[key]["steps_per_s"]

    def rounds(key: str) -> np.ndarray:
        return np.asarray(stats[key]["per_round"])

    sim, upd, plain, lgrl = (
        sps("sim_only"),
        sps("update_only"),
        sps("ours_td3"),
        sps("ours_lgrl_td3"),
    )
    limit, serial = min(sim, upd), 1.0 / (1.0 / sim + 1.0 / upd)
    overhead_rounds = rounds("ours_td3") / rounds("ours_lgrl_td3") - 1.0
    summary = {
        "limit_steps_per_s": limit,
        "limit_is": "sim-only" if sim <= upd else "update-only",
        "ours_fraction_of_limit": plain / limit,
        "serial_bound_steps_per_s": serial,
        "ours_fraction_of_serial_bound": plain / serial,
        # (wall per env step of LGRL) / (wall per env step of plain TD3) - 1: the median over the
        # interleaved rounds is the headline (robust to a round hit by a load spike), the
        # whole-run ratio is given beside it.
        "lgrl_overhead_median": float(np.median(overhead_rounds)),
        "lgrl_overhead": plain / lgrl - 1.0,
        "lgrl_overhead_per_round": overhead_rounds.tolist(),
        "lgrl_overhead_target_max": TARGET_OVERHEAD,
    }
    if sb3_desc is not None:
        summary["ours_over_sb3"] = plain / sps("sb3_td3")
        ratio_rounds = rounds("ours_td3") / rounds("sb3_td3")
        summary["ours_over_sb3_median"] = float(np.median(ratio_rounds))
        summary["ours_over_sb3_per_round"] = ratio_rounds.tolist()
        summary["ours_over_sb3_target_min"] = TARGET_RATIO
        summary["sb3_vec_env"] = sb3_desc
    return summary


def print_table(r: dict) -> None:
    v, s = r["versions"], r["summary"]
    print(
        f"torch {v['torch']}, mani-skill {v['mani_skill']}, sapien {v['sapien']}, "
        f"gymnasium {v['gymnasium']}, stable-baselines3 {v['stable_baselines3']}; "
        f"{v['cpus_usable']} CPUs usable ({v['cpu_count']} in the machine), "
        f"load avg at the end {r['load_avg_1min_at_end']:.2f}"
    )
    print(
        f"{r['task']} state / pd_ee_delta_pose / sparse, {r['episode_steps']}-step episodes, "
        f"{r['num_envs']} workers, torch threads {r['torch_threads']}, batch {r['batch_size']}, "
        f"hidden {tuple(r['hidden_sizes'])}, UTD {r['utd_ratio']}, learning_starts "
        f"{r['learning_starts']}; {r['steps']} timed env steps per row in {r['rounds']} "
        f"interleaved rounds, after {r['warmup']} warm-up"
    )
    print()
    print(f"{'row':<32}{'env-steps/s':>12}{'rounds min-max':>17}{'ms/step':>9}{'upd/step':>10}")
    for row in r["rows"].values():
        upd = row.get("critic_updates_per_env_step")
        spread = f"{min(row['per_round']):.0f}-{max(row['per_round']):.0f}"
        print(
            f"{row['name']:<32}{row['steps_per_s']:>12.1f}{spread:>17}"
            f"{1000 / row['steps_per_s']:>9.2f}{'' if upd is None else f'{upd:.2f}':>10}"
        )
    print()

    def span(xs: list[float], pct: bool = False) -> str:
        f = (lambda x: f"{100 * x:+.0f} %") if pct else (lambda x: f"{x:.2f}x")
        return f"rounds {f(min(xs))} .. {f(max(xs))}"

    if "ours_over_sb3" in s:
        print(f"SB3 env: {s['sb3_vec_env']}")
        print(
            f"ours TD3 / SB3 TD3:            {s['ours_over_sb3']:.2f}x whole run, "
            f"{s['ours_over_sb3_median']:.2f}x median of rounds "
            f"({span(s['ours_over_sb3_per_round'])}; target >= {s['ours_over_sb3_target_min']})"
        )
    print(
        f"limit = min(sim, update):      {s['limit_steps_per_s']:.1f} env-steps/s "
        f"({s['limit_is']}); ours TD3 reaches {100 * s['ours_fraction_of_limit']:.1f} %"
    )
    print(
        f"serial bound 1/(1/sim+1/upd):  {s['serial_bound_steps_per_s']:.1f} env-steps/s; "
        f"ours TD3 reaches {100 * s['ours_fraction_of_serial_bound']:.1f} %"
    )
    print(
        f"LGRL overhead per env step:    {100 * s['lgrl_overhead_median']:+.1f} % median of "
        f"{len(s['lgrl_overhead_per_round'])} rounds, {100 * s['lgrl_overhead']:+.1f} % whole run "
        f"({span(s['lgrl_overhead_per_round'], pct=True)}; "
        f"target <= {100 * s['lgrl_overhead_target_max']:.0f} %)"
    )


if __name__ == "__main__":
    main()
