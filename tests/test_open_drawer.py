"""OpenDrawer-v1: the cabinet and drawer built from code, its adapter, and its plan's base policy."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

import lgrl.tasks.open_drawer  # noqa: F401  # registers the env and its adapter
from lgrl.envs.batched import make_env
from lgrl.envs.registry import get_adapter, task_ids
from lgrl.envs.scene import Joint, Role
from lgrl.planning.store import load_plan
from lgrl.rollout import run_episodes, zero_policy
from lgrl.tasks.open_drawer import OPEN_DISTANCE, OPEN_MARGIN
from lgrl.train.evaluate import evaluate, make_eval_env

TASK = "OpenDrawer-v1"


def test_registered_with_a_prismatic_drawer_and_a_one_alternative_plan() -> None:
    assert TASK in task_ids()
    adapter = get_adapter(TASK)
    scene = adapter.scene()
    drawer = scene.object("Drawer")
    assert drawer.role is Role.JOINTED
    assert drawer.joint is not None
    assert (drawer.joint.type, drawer.joint.axis) == ("prismatic", "pull_axis")
    assert isinstance(drawer.joint, Joint)
    assert {"handle"} <= set(drawer.keypoints) and {"pull_axis", "handle_axis"} <= set(drawer.axes)
    cabinet = scene.object("Cabinet")
    assert cabinet.role is Role.FIXED and "handle_opened" in cabinet.keypoints
    plan = load_plan(TASK)
    assert plan.provenance.source == "reference"
    assert [(s.name, len(s.alternatives)) for s in plan.primitives] == [
        ("pick", 1),
        ("transport", 1),
    ]


@pytest.mark.sim
def test_the_base_policy_built_from_the_adapter_opens_the_drawer() -> None:
    """The scripted expert is the plan's base policy: grasp the handle, pull the drawer out."""
    profile = get_adapter(TASK).profile()
    with make_eval_env(TASK, load_plan(TASK), profile.episode_steps, profile.residual, None) as env:
        result = evaluate(env, None, episodes=3, seed=0)
        assert sum(result.successes) >= 2
        longer = evaluate(env, None, episodes=20, seed=100)
    print(
        f"\n{TASK} LLM-only base policy: success {longer.success_rate:.2f} over "
        f"{longer.episodes} episodes, mean length {np.mean(longer.lengths):.1f} steps"
    )


@pytest.fixture(scope="module")
def drawer_env() -> Iterator[Any]:
    env = gym.make(TASK, obs_mode="state", control_mode="pd_ee_delta_pose", sim_backend="cpu")
    yield env.unwrapped
    env.close()  # type: ignore[no-untyped-call]  # gymnasium leaves close() unannotated


def _frames(env: Any) -> Any:
    adapter = get_adapter(TASK)
    return adapter.frames(adapter.read_state(env))


@pytest.mark.sim
def test_the_handle_keypoint_follows_the_drawer_joint(drawer_env: Any) -> None:
    env = drawer_env
    env.reset(seed=3)
    closed = _frames(env)
    handle0 = closed["Drawer"].keypoint_world("handle")
    front = closed["Cabinet"].axis_world("front_axis")
    # The keypoint is the simulated handle; the pull axis is horizontal, out of the front.
    assert torch.allclose(handle0, env.handle_pos, atol=1e-4)
    assert torch.allclose(closed["Drawer"].axis_world("pull_axis"), front, atol=1e-5)
    assert abs(float(front[0, 2])) < 1e-5 and float(front[0, 0]) < 0  # towards the robot

    for opening in (0.07, OPEN_DISTANCE + OPEN_MARGIN):
        env.cabinet.set_qpos(torch.tensor([[opening]]))
        frames = _frames(env)
        handle = frames["Drawer"].keypoint_world("handle")
        assert torch.allclose(handle, env.handle_pos, atol=1e-4)
        assert torch.allclose(handle, handle0 + opening * front, atol=1e-4)
        assert bool(env.evaluate()["success"][0]) == (opening >= OPEN_DISTANCE)
    # Cabinet.handle_opened is where the handle is at the plan's opening, closed or open.
    opened = frames["Cabinet"].keypoint_world("handle_opened")
    assert torch.allclose(opened, handle, atol=1e-4)
    assert torch.allclose(closed["Cabinet"].keypoint_world("handle_opened"), opened, atol=1e-5)


@pytest.mark.sim
def test_the_drawer_stays_closed_and_zero_actions_never_succeed(drawer_env: Any) -> None:
    env = drawer_env
    env.reset(seed=5)
    for _ in range(20):
        env.step(np.zeros(7))
    assert abs(float(env.opening[0])) < 1e-3
    with make_env(TASK, 1, max_episode_steps=20) as batched:
        assert (
            run_episodes(batched, zero_policy(batched.adapter.robot), 2, seed=0).success_rate == 0.0
        )
