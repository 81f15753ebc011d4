"""TakeUmbrellaOutOfUmbrellaStand-v1: the task built from code, its adapter, and its plan's base
policy with each of its two pick alternatives (from the top, from the side)."""

from __future__ import annotations

import importlib
import math
from collections.abc import Iterator

import pytest
import torch

from lgrl.envs.batched import make_env
from lgrl.envs.registry import get_adapter, task_ids
from lgrl.envs.scene import Role
from lgrl.planning.store import load_plan
from lgrl.residual.env import ResidualEnv
from lgrl.rollout import run_episodes, zero_policy
from lgrl.train.evaluate import evaluate, make_eval_env

# Discover the built-in and entry-point tasks first so that they keep the first places in the
# registry (tests/test_adapters.py checks them), then import this task's module: it registers it.
task_ids()
_task_module = importlib.import_module("lgrl.tasks.take_umbrella_out_of_umbrella_stand")
TASK = "TakeUmbrellaOutOfUmbrellaStand-v1"
ENV = _task_module.TakeUmbrellaOutOfUmbrellaStandEnv
TOP, SIDE = 0, 1


def test_registered_with_roles_and_a_plan_with_two_picks() -> None:
    assert TASK in task_ids()
    adapter = get_adapter(TASK)
    scene = adapter.scene()
    assert scene.object("Umbrella").role is Role.GRASPABLE
    assert scene.object("Stand").role is Role.FIXED
    plan = load_plan(TASK)  # validated against the scene
    assert plan.provenance.source == "reference"
    assert [(s.name, len(s.alternatives)) for s in plan.primitives] == [
        ("pick", 2),
        ("transport", 1),
    ]
    top, side = (a.spec for a in plan.primitives[0].alternatives)
    assert top.z_axis == "ABSOLUTE_VERTICAL" and side.z_axis == "Stand.side_approach"
    assert top.position == side.position == "Umbrella.handle"


@pytest.fixture(scope="module")
def eval_env() -> Iterator[ResidualEnv]:
    profile = get_adapter(TASK).profile()
    with make_eval_env(TASK, load_plan(TASK), profile.episode_steps, profile.residual, None) as env:
        yield env


@pytest.mark.sim
@pytest.mark.parametrize("alternative", [TOP, SIDE], ids=["top", "side"])
def test_the_base_policy_takes_the_umbrella_out_with_either_grasp(
    eval_env: ResidualEnv, alternative: int
) -> None:
    """The scripted expert is the plan's base policy, pinned to one way of picking the handle."""
    eval_env.fixed_alternatives = {0: alternative}
    result = evaluate(eval_env, None, episodes=3, seed=alternative)
    assert sum(result.successes) >= 2, result.successes
    assert all(c[0] == alternative for c in result.choices)


@pytest.mark.sim
def test_the_frames_follow_the_sim_and_no_grasp_means_no_success() -> None:
    with make_env(TASK, 1, max_episode_steps=20) as env:
        _, state = env.reset(seed=3)
        frames = env.adapter.frames(state)
        umbrella, stand = frames["Umbrella"], frames["Stand"]
        tip = umbrella.keypoint_world("tip")
        handle = umbrella.keypoint_world("handle")
        opening = stand.keypoint_world("opening")
        above = stand.keypoint_world("above")
        # The umbrella stands upright on the stand's floor, its handle out of the tube.
        assert torch.allclose(tip[:, :2], opening[:, :2], atol=0.005)
        assert abs(float(tip[0, 2]) - ENV.floor_thickness) < 0.002
        assert abs(float(opening[0, 2]) - ENV.stand_height) < 1e-5
        assert float(handle[0, 2]) > float(opening[0, 2]) + 0.1
        shaft = umbrella.axis_world("shaft_axis")
        assert float(shaft[0, 2]) > math.cos(math.radians(3))
        # "above" is clear of the stand, straight over the opening.
        assert torch.allclose(above[:, :2], opening[:, :2], atol=1e-5)
        assert float(above[0, 2] - opening[0, 2]) > ENV.clear_margin
        # The side approach points from the robot towards the stand, tilted down.
        side = stand.axis_world("side_approach")
        towards = opening[:, :2] - state["robot_base"][:, :2]
        assert abs(float(side.norm()) - 1.0) < 1e-5
        assert float(side[0, 2]) < -0.1
        cos = torch.nn.functional.cosine_similarity(side[:, :2], towards, dim=-1)
        assert float(cos[0]) > 0.999
        assert run_episodes(env, zero_policy(env.adapter.robot), 2, seed=0).success_rate == 0.0
