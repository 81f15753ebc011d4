"""Run whole episodes of a batched env under a policy and collect per-episode outcomes.

Shared by ``lgrl rollout`` and evaluation: a policy is any callable mapping (obs, state) to
(num_envs, action_dim) actions. Episodes are counted as they finish in any env, so with N envs the last batch
may overshoot; exactly ``episodes`` outcomes are returned.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from numpy.typing import NDArray

from lgrl.envs.batched import BatchedEnv
from lgrl.envs.state import TaskState
from lgrl.robot import RobotDescription

Policy = Callable[[torch.Tensor, TaskState], torch.Tensor]

#: A failed episode counts as stalled when the TCP moved less than ``STALL_SPEED`` metres per step
#: for its last ``STALL_STEPS`` steps while its plan (if any) was unfinished: the arm stopped
#: short of a target it could not reach, not a policy that ran out of time while moving.
STALL_STEPS = 10
STALL_SPEED = 1e-3


@dataclass
class RolloutResult:
    """Outcomes of finished episodes, in the order they ended."""

    successes: list[bool] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    frames: list[NDArray[np.uint8]] = field(default_factory=list)  # env 0's RGB (H, W, 3)
    #: Per finished episode of env 0 (with ``record_frames``): its index in the result and the
    #: end (exclusive) of its frames in ``frames``.
    frame_ends: list[tuple[int, int]] = field(default_factory=list)
    #: Per episode, the alternative each primitive took (envs that report ``info["chosen"]``,
    #: i.e. the residual env; empty otherwise).
    choices: list[tuple[int, ...]] = field(default_factory=list)
    #: Per episode, the primitive (P = the plan had finished) and phase acting at its last step
    #: (envs that report ``info["primitive"]`` and ``info["phase"]``; empty otherwise).
    ended_in: list[tuple[int, int]] = field(default_factory=list)
    #: Per episode, whether it failed with the arm stalled (:data:`STALL_STEPS`).
    stalled: list[bool] = field(default_factory=list)
    #: Per episode, its steps whose end-effector target had no IK solution (the arm could not
    #: reach it; :mod:`lgrl.control.ik`).
    unreachable_steps: list[int] = field(default_factory=list)

    @property
    def episodes(self) -> int:
        return len(self.successes)

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.successes)) if self.successes else 0.0

    def to_dict(self) -> dict[str, float]:
        return {
            "episodes": self.episodes,
            "success_rate": self.success_rate,
            "mean_return": float(np.mean(self.returns)) if self.returns else 0.0,
            "mean_length": float(np.mean(self.lengths)) if self.lengths else 0.0,
            "stalled": int(sum(self.stalled)),
            "unreachable": int(sum(steps > 0 for steps in self.unreachable_steps)),
        }

    def episode_frames(self) -> list[tuple[int, list[NDArray[np.uint8]]]]:
        """(episode index, its frames) of each finished episode of env 0 that was recorded."""
        out, start = [], 0
        for episode, end in self.frame_ends:
            out.append((episode, self.frames[start:end]))
            start = end
        return out

    def by_alternative(self, primitive: int) -> dict[int, tuple[int, float]]:
        """Alternative of ``primitive`` -> (episodes that took it, their success rate)."""
        out: dict[int, list[bool]] = {}
        for chosen, success in zip(self.choices, self.successes, strict=True):
            out.setdefault(chosen[primitive], []).append(success)
        return {i: (len(v), float(np.mean(v))) for i, v in sorted(out.items())}


def zero_policy(robot: RobotDescription) -> Policy:
    """Hold still with the gripper open (the task adapter's ``robot`` says where that is)."""

    def act(obs: torch.Tensor, state: TaskState) -> torch.Tensor:
        action = torch.zeros(obs.shape[0], robot.action_dim, device=obs.device)
        action[:, robot.gripper_index] = robot.gripper_open
        return action

    return act


def random_policy(robot: RobotDescription, seed: int = 0) -> Policy:
    """Uniform random actions in [-1, 1] of ``robot``'s action space, reproducible by ``seed``."""
    generator = torch.Generator().manual_seed(seed)

    def act(obs: torch.Tensor, state: TaskState) -> torch.Tensor:
        action = torch.rand(obs.shape[0], robot.action_dim, generator=generator) * 2 - 1
        return action.to(obs.device)

    return act


def run_episodes(
    env: BatchedEnv,
    policy: Policy,
    episodes: int,
    seed: int | None = None,
    record_frames: bool = False,
    on_episode: Callable[[RolloutResult], None] | None = None,
) -> RolloutResult:
    """Step ``env`` under ``policy`` until ``episodes`` episodes have ended.

    An episode succeeds if the task reported success at any step of it (ManiSkill's
    ``success_once``), which is what the LGRL paper and ManiSkill's evaluations count.
    ``record_frames`` keeps env 0's rendered frames (needs ``render_mode='rgb_array'``).
    """
    result = RolloutResult()
    obs, state = env.reset(seed=seed)
    returns = torch.zeros(env.num_envs)
    lengths = torch.zeros(env.num_envs, dtype=torch.long)
    still = torch.zeros(env.num_envs, dtype=torch.long)  # steps in a row without TCP motion
    unreachable = torch.zeros(env.num_envs, dtype=torch.long)
    while result.episodes < episodes:
        if record_frames:
            result.frames.append(env.render()[0])
        step = env.step(policy(obs, state))
        returns += step.reward.cpu()
        lengths += 1
        moved = (step.final_state.tcp_pose[:, :3] - state.tcp_pose[:, :3]).norm(dim=-1).cpu()
        still = torch.where(moved < STALL_SPEED, still + 1, 0)
        if "ik_failed" in step.final_state:
            unreachable += (step.final_state["ik_failed"].reshape(-1).cpu() > 0.5).long()
        ever_success = step.episode_success
        for i in torch.nonzero(step.done.cpu()).reshape(-1).tolist():
            if result.episodes >= episodes:
                break
            result.successes.append(bool(ever_success[i]))
            result.returns.append(float(returns[i]))
            result.lengths.append(int(lengths[i]))
            unfinished = True
            if "chosen" in step.info:
                result.choices.append(tuple(int(c) for c in step.info["chosen"][i].tolist()))
            if "primitive" in step.info and "phase" in step.info:
                primitive = int(step.info["primitive"][i])
                result.ended_in.append((primitive, int(step.info["phase"][i])))
                unfinished = primitive < int(step.info["chosen"].shape[1])
            stopped = bool(still[i] >= STALL_STEPS) and unfinished
            result.stalled.append(stopped and not result.successes[-1])
            result.unreachable_steps.append(int(unreachable[i]))
            if record_frames and i == 0:
                result.frame_ends.append((result.episodes - 1, len(result.frames)))
            if on_episode:
                on_episode(result)
        done = step.done.cpu()
        returns[done], lengths[done], still[done], unreachable[done] = 0.0, 0, 0, 0
        obs, state = step.obs, step.state
    return result
