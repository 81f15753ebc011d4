"""A reward function's behaviour on a short rollout: statistics a user reads before training.

Serves ``lgrl reward check``: the reward runs in its sandbox on the states of a few episodes of the
real task under a simple policy, and what comes out is summarised (spread, NaN/inf share, time per
call), so a reward that is constant, explodes or is slow shows before hours of training do.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from lgrl.envs.batched import BatchedEnv
from lgrl.rollout import Policy
from lgrl.text2reward.function import RewardFunction


@dataclass(frozen=True)
class RewardCheck:
    """Per-step rewards over ``steps`` env-steps of ``episodes`` finished episodes.

    The statistics are over the finite rewards (NaN when none is); ``finite_fraction`` is the
    share of env-steps whose reward was finite.
    """

    episodes: int
    steps: int
    mean: float
    std: float
    min: float
    max: float
    finite_fraction: float
    call_ms_mean: float
    call_ms_max: float
    startup_s: float

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)


def check_reward(
    reward: RewardFunction,
    env: BatchedEnv,
    policy: Policy,
    episodes: int,
    seed: int | None = 0,
) -> RewardCheck:
    """Step ``env`` under ``policy`` until ``episodes`` episodes ended, scoring every step.

    The reward of a step is computed on the state its action led to (``final_state``, the state
    before an auto-reset), as a trainer would.
    """
    reward.start()
    startup = reward.sandbox.startup_s or 0.0
    obs, state = env.reset(seed=seed)
    rewards: list[NDArray[np.float32]] = []
    calls: list[float] = []
    finished = 0
    while finished < episodes:
        action = policy(obs, state)
        out = env.step(action)
        began = time.perf_counter()
        rewards.append(reward.evaluate(out.final_state, action, finite=False))
        calls.append(time.perf_counter() - began)
        finished += int(out.done.sum())
        obs, state = out.obs, out.state
    values = np.concatenate(rewards)
    finite = values[np.isfinite(values)]
    stats = [float(f(finite)) if finite.size else float("nan") for f in (np.mean, np.std)]
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (np.nan, np.nan)
    return RewardCheck(
        episodes=finished,
        steps=int(values.size),
        mean=stats[0],
        std=stats[1],
        min=low,
        max=high,
        finite_fraction=float(finite.size / values.size),
        call_ms_mean=1e3 * float(np.mean(calls)),
        call_ms_max=1e3 * float(np.max(calls)),
        startup_s=startup,
    )
