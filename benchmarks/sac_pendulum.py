"""lgrl's SACAgent against Stable-Baselines3's SAC on Gymnasium's Pendulum-v1, same settings.

Run it from the repository root (SB3 is the benchmark-only extra: ``pip install -e '.[bench]'``)::

    .venv/bin/python benchmarks/sac_pendulum.py                       # 20k env steps, seed 0
    .venv/bin/python benchmarks/sac_pendulum.py --seeds 0 1 2 --out curves.csv

Both learners get the same settings: networks (256, 256) for the actor and each of the two critics,
Adam lr 3e-4 for actor, critics and temperature, batch 256, gamma 0.99, tau 0.005, automatic entropy
tuning from alpha = 1 towards -act_dim, one gradient step per env step after ``--learning-starts``
(1000) uniform-random steps, a replay buffer holding the whole run, one torch thread (``--threads``).
This is SAC as a plain policy, not a residual, so ours runs with ``zero_init_mean=False`` (the
ordinary random init of the mean head; with the uniform warm-up the init hardly matters) and
``uniform_warmup=True`` (SB3's random actions before learning starts). Pendulum's action range is
[-2, 2]: ours acts in [-1, 1], scaled by 2 (SB3 rescales the same way internally).

Known differences left as they are: SB3 clamps the log-std to [-20, 2], ours maps it smoothly into
[-5, 2]; SB3 starts learning one step later (``num_timesteps > learning_starts``).

Per learner and seed it prints the mean episodic return of the last 10 training episodes, the mean
(and std) of a deterministic evaluation over 10 episodes (``--eval-episodes``; same env seeds for
both), training env-steps/s (wall clock, evaluation excluded; other load on the machine counts),
and whether the target -- a deterministic-evaluation mean return above -250 within ``--steps`` env
steps -- is met. ``--out`` writes every training episode's return as CSV (impl, seed, episode,
env_step, return). The figures are measurements; the script asserts nothing.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
import torch

from lgrl.rl.sac import SACAgent, SACConfig

ENV_ID = "Pendulum-v1"
HIDDEN = (256, 256)
TARGET_RETURN = -250.0
ACTION_SCALE = 2.0  # Pendulum's torque limit
Array = npt.NDArray[Any]


@dataclass
class Result:
    """One learner's run on one seed."""

    impl: str
    seed: int
    episode_returns: list[tuple[int, float]] = field(default_factory=list)  # (env step, return)
    train_seconds: float = 0.0
    steps: int = 0
    eval_returns: list[float] = field(default_factory=list)

    @property
    def last10(self) -> float:
        return float(np.mean([r for _, r in self.episode_returns[-10:]]))

    @property
    def eval_mean(self) -> float:
        return float(np.mean(self.eval_returns))

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.train_seconds


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=20_000, help="training env steps per run")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="one run per seed and learner")
    p.add_argument("--out", default=None, help="CSV file for the learning curves")
    p.add_argument("--learning-starts", type=int, default=1000, help="uniform-random steps first")
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--threads", type=int, default=1, help="torch.set_num_threads for both")
    p.add_argument("--impl", choices=["both", "ours", "sb3"], default="both")
    return p.parse_args()


def evaluate(policy: Any, seed: int, episodes: int) -> list[float]:
    """Deterministic returns; ``policy`` maps one obs (numpy) to one env action (numpy)."""
    env = gym.make(ENV_ID)
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=10_000 + 100 * seed + i)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy(obs))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()  # type: ignore[no-untyped-call]
    return returns


def run_ours(args: argparse.Namespace, seed: int) -> Result:
    config = SACConfig(
        gamma=0.99,
        tau=0.005,
        actor_lr=3e-4,
        critic_lr=3e-4,
        alpha_lr=3e-4,
        batch_size=256,
        buffer_size=args.steps,
        learning_starts=args.learning_starts,
        uniform_warmup=True,
        zero_init_mean=False,
        hidden_sizes=HIDDEN,
        seed=seed,
    )
    env = gym.make(ENV_ID)
    obs_shape, act_shape = env.observation_space.shape, env.action_space.shape
    assert obs_shape is not None and act_shape is not None
    agent = SACAgent(obs_shape[0], act_shape[0], config)
    result = Result("ours", seed, steps=args.steps)
    obs_np, _ = env.reset(seed=seed)
    obs = torch.as_tensor(obs_np, dtype=torch.float32).unsqueeze(0)
    episode_return = 0.0
    start = time.perf_counter()
    for step in range(1, args.steps + 1):
        action = agent.act(obs)
        next_np, reward, terminated, truncated, _ = env.step(ACTION_SCALE * action[0].numpy())
        next_obs = torch.as_tensor(next_np, dtype=torch.float32).unsqueeze(0)
        agent.observe(
            obs,
            action,
            torch.tensor([float(reward)]),
            next_obs,
            torch.tensor([terminated]),
            torch.tensor([truncated]),
        )
        if agent.ready_to_update():
            agent.update()
        episode_return += float(reward)
        if terminated or truncated:
            result.episode_returns.append((step, episode_return))
            episode_return = 0.0
            next_np, _ = env.reset()
            next_obs = torch.as_tensor(next_np, dtype=torch.float32).unsqueeze(0)
        obs = next_obs
    result.train_seconds = time.perf_counter() - start
    env.close()  # type: ignore[no-untyped-call]

    def policy(o: Array) -> Array:
        x = torch.as_tensor(o, dtype=torch.float32).unsqueeze(0)
        out: Array = ACTION_SCALE * agent.act(x, deterministic=True)[0].numpy()
        return out

    result.eval_returns = evaluate(policy, seed, args.eval_episodes)
    return result


def run_sb3(args: argparse.Namespace, seed: int) -> Result:
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    result = Result("sb3", seed, steps=args.steps)

    class EpisodeReturns(BaseCallback):
        """Collects the returns SB3's Monitor wrapper reports at each episode's end."""

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    result.episode_returns.append((self.num_timesteps, float(info["episode"]["r"])))
            return True

    env = gym.make(ENV_ID)
    env.reset(seed=seed)
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=3e-4,
        buffer_size=args.steps,
        learning_starts=args.learning_starts,
        batch_size=256,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=1,
        ent_coef="auto",
        target_entropy="auto",
        policy_kwargs={"net_arch": list(HIDDEN)},
        seed=seed,
        device="cpu",
    )
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps, callback=EpisodeReturns())
    result.train_seconds = time.perf_counter() - start

    def policy(o: Array) -> Array:
        action, _ = model.predict(o, deterministic=True)
        out: Array = action
        return out

    result.eval_returns = evaluate(policy, seed, args.eval_episodes)
    return result


def write_curves(path: str, results: list[Result]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["impl", "seed", "episode", "env_step", "return"])
        for r in results:
            for i, (step, ret) in enumerate(r.episode_returns):
                writer.writerow([r.impl, r.seed, i, step, f"{ret:.3f}"])


def main() -> None:
    args = parse_args()
    torch.set_num_threads(args.threads)
    runners = {"ours": run_ours, "sb3": run_sb3}
    impls = ["ours", "sb3"] if args.impl == "both" else [args.impl]
    results = []
    for seed in args.seeds:
        for impl in impls:
            print(
                f"training {impl} SAC on {ENV_ID}, seed {seed}, {args.steps} steps ...", flush=True
            )
            results.append(runners[impl](args, seed))
    print()
    header = (
        f"{'impl':<5} {'seed':>4} {'last-10 train':>13} {'eval mean':>10} {'eval std':>8} "
        f"{'steps/s':>8}  target (eval > {TARGET_RETURN:g} in {args.steps} steps)"
    )
    print(header)
    for r in results:
        met = "met" if r.eval_mean > TARGET_RETURN else "NOT met"
        print(
            f"{r.impl:<5} {r.seed:>4} {r.last10:>13.1f} {r.eval_mean:>10.1f} "
            f"{np.std(r.eval_returns):>8.1f} {r.steps_per_second:>8.1f}  {met}"
        )
    if len(args.seeds) > 1:
        for impl in impls:
            mine = [r for r in results if r.impl == impl]
            evals = [r.eval_mean for r in mine]
            print(
                f"{impl:<5}  all {statistics.mean(r.last10 for r in mine):>13.1f} "
                f"{statistics.mean(evals):>10.1f} {statistics.pstdev(evals):>8.1f} "
                f"{statistics.mean(r.steps_per_second for r in mine):>8.1f}  "
                f"{sum(e > TARGET_RETURN for e in evals)}/{len(evals)} seeds met"
            )
    if args.out:
        write_curves(args.out, results)
        print(f"curves: {args.out}")


if __name__ == "__main__":
    main()
