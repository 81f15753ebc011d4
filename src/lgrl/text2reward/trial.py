"""A trial run of reward code on a made-up state, to catch run-time errors without a simulator.

An LLM's reward function can pass the static check and still fail on its first call (a field that
does not exist, a shape mismatch, a division by zero). Running it once on a random but plausible
task state (positions of a few decimetres, unit quaternions, 0/1 flags) finds most of these in a
fraction of a second, so the generator can re-ask with the error before any training starts.
"""

from __future__ import annotations

import torch

from lgrl.envs.adapters.base import TaskAdapter
from lgrl.envs.state import TaskState
from lgrl.sandbox import SandboxLimits
from lgrl.text2reward.fields import EnvAbstraction
from lgrl.text2reward.function import RewardFunction

#: Per-env widths of state entries that hold a pose: position (3) then quaternion (4).
_POSE_WIDTH = 7
_FLAGS = frozenset({"success"})
_GRASP_PREFIX = "grasped/"


def synthetic_state(adapter: TaskAdapter, num_envs: int = 4, seed: int = 0) -> TaskState:
    """A random task state of the adapter's layout.

    Poses ((7,) entries) get positions of a few decimetres and unit quaternions, flags 0 or 1, and
    every other entry (sizes, radii, goal points) values in [0.02, 0.3]: positive, so that code
    dividing by a size is not refused for a zero no real state has.
    """
    generator = torch.Generator().manual_seed(seed)
    values: dict[str, torch.Tensor] = {}
    for name, shape in adapter.layout().fields:
        if shape == (_POSE_WIDTH,):
            value = torch.randn((num_envs, *shape), generator=generator) * 0.2
            quat = torch.randn((num_envs, 4), generator=generator)
            value[:, 3:] = quat / quat.norm(dim=-1, keepdim=True)
        elif name in _FLAGS or name.startswith(_GRASP_PREFIX):
            value = torch.randint(0, 2, (num_envs, *shape), generator=generator).float()
        else:
            value = 0.02 + 0.28 * torch.rand((num_envs, *shape), generator=generator)
        values[name] = value
    return TaskState(values)


def trial_run(
    source: str,
    abstraction: EnvAbstraction,
    limits: SandboxLimits | None = None,
    num_envs: int = 4,
) -> None:
    """Run the code once in the sandbox on a synthetic state and a random action; raises the
    one-line :class:`~lgrl.sandbox.SandboxError` of whatever went wrong."""
    state = synthetic_state(abstraction.adapter, num_envs)
    generator = torch.Generator().manual_seed(1)
    action = torch.rand((num_envs, abstraction.adapter.robot.action_dim), generator=generator)
    with RewardFunction(source, abstraction, limits) as reward:
        reward(state, action * 2 - 1)
