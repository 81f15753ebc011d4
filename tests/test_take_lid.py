"""TakeLidOffSaucepan-v1: the task built from code, its adapter, and its plan's base policy."""

from __future__ import annotations

import pytest
import torch

from lgrl.envs.batched import make_env
from lgrl.envs.registry import get_adapter, task_ids
from lgrl.envs.scene import Role
from lgrl.planning.store import load_plan
from lgrl.rollout import run_episodes, zero_policy
from lgrl.train.evaluate import evaluate, make_eval_env

TASK = "TakeLidOffSaucepan-v1"


def test_registered_through_the_entry_point_with_roles_and_plan() -> None:
    assert TASK in task_ids()
    adapter = get_adapter(TASK)
    scene = adapter.scene()
    assert scene.object("Lid").role is Role.GRASPABLE
    assert scene.object("Saucepan").role is Role.FIXED
    plan = load_plan(TASK)
    assert plan.provenance.source == "reference"
    assert [(s.name, len(s.alternatives)) for s in plan.primitives] == [
        ("pick", 1),
        ("transport", 1),
    ]


@pytest.mark.sim
def test_the_base_policy_built_from_the_adapter_lifts_the_lid() -> None:
    """The scripted expert is the plan's base policy: pick the knob, lift the lid above the pan."""
    profile = get_adapter(TASK).profile()
    with make_eval_env(TASK, load_plan(TASK), profile.episode_steps, profile.residual, None) as env:
        result = evaluate(env, None, episodes=3, seed=0)
    # 0.98 over 50 episodes; the simulator is not bit-reproducible, so allow one miss.
    assert sum(result.successes) >= 2


@pytest.mark.sim
def test_the_lid_keypoints_follow_the_sim_and_no_grasp_means_no_success() -> None:
    with make_env(TASK, 1, max_episode_steps=20) as env:
        _, state = env.reset(seed=3)
        frames = env.adapter.frames(state)
        knob = frames["Lid"].keypoint_world("knob")
        rim = frames["Saucepan"].keypoint_world("rim")
        lid = state.object_pose("Lid")[:, :3]
        # The lid rests on the rim, the knob stands above the lid's centre.
        assert torch.allclose(lid[:, :2], rim[:, :2], atol=1e-3)
        assert 0.0 < float(lid[0, 2] - rim[0, 2]) < 0.01
        assert torch.allclose(knob[:, :2], lid[:, :2], atol=1e-3) and knob[0, 2] > lid[0, 2]
        assert run_episodes(env, zero_policy(env.adapter.robot), 2, seed=0).success_rate == 0.0
