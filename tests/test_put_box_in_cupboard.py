"""PutBoxInCupboard-v1: the task built from code, its adapter, its 2 x 2 plan and why only one
combination of affordances works (side grasp + upright placement)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch

import lgrl.tasks.put_box_in_cupboard as task  # registers the env and its adapter
from lgrl.envs.batched import make_env
from lgrl.envs.registry import get_adapter, task_ids
from lgrl.envs.scene import Role
from lgrl.envs.state import TaskState
from lgrl.planning.store import load_plan
from lgrl.residual.env import ResidualEnv
from lgrl.rollout import RolloutResult, run_episodes
from lgrl.train.evaluate import evaluate, make_eval_env

TASK = task.TASK_ID
CORRECT = {0: task.SIDE_GRASP, 1: task.UPRIGHT_PLACEMENT}


def test_registered_with_roles_and_a_two_by_two_plan() -> None:
    assert TASK in task_ids()
    adapter = get_adapter(TASK)
    scene = adapter.scene()
    assert scene.object("Box").role is Role.GRASPABLE
    assert scene.object("Cupboard").role is Role.FIXED
    plan = load_plan(TASK)
    assert plan.provenance.source == "reference"
    assert [(s.name, len(s.alternatives)) for s in plan.primitives] == [
        ("pick", 2),
        ("transport", 2),
    ]
    assert plan.primitives[1].mode.value == "PLACE"  # type: ignore[attr-defined]


def test_the_planner_is_not_told_about_the_hidden_constraints() -> None:
    text = str(get_adapter(TASK).scene().to_dict()).lower()
    for word in ("tilt", "limit", "penalt", "collision", "contact", "degree"):
        assert word not in text


@pytest.fixture(scope="module")
def eval_env() -> Iterator[ResidualEnv]:
    profile = get_adapter(TASK).profile()
    env = make_eval_env(TASK, load_plan(TASK), profile.episode_steps, profile.residual, None)
    yield env
    env.close()


class _Recorder:
    """A zero-residual policy that records the hidden-constraint fields of the task state."""

    def __init__(self, action_dim: int) -> None:
        self.action_dim = action_dim
        self.max_tilt = 0.0
        self.contact_steps = 0

    def __call__(self, obs: torch.Tensor, state: TaskState) -> torch.Tensor:
        self.max_tilt = max(self.max_tilt, float(state["box_tilt"].max()))
        self.contact_steps += int(state["robot_cupboard_contact"].sum())
        return torch.zeros(obs.shape[0], self.action_dim)


def _pinned(
    env: ResidualEnv, pick: int, place: int, episodes: int
) -> tuple[RolloutResult, _Recorder]:
    env.fixed_alternatives = {0: pick, 1: place}
    recorder = _Recorder(env.action_dim)
    try:
        return run_episodes(env, recorder, episodes, seed=0), recorder
    finally:
        env.fixed_alternatives = {}


@pytest.mark.sim
def test_the_scripted_expert_side_grasp_and_upright_placement_succeeds(
    eval_env: ResidualEnv,
) -> None:
    """The plan's base policy with the working affordances pinned puts the box in the cupboard."""
    eval_env.fixed_alternatives = dict(CORRECT)
    try:
        result = evaluate(eval_env, None, episodes=3, seed=0)
    finally:
        eval_env.fixed_alternatives = {}
    assert sum(result.successes) >= 2
    # No hidden penalty outweighs the intrinsic rewards of an episode that succeeds.
    wins = [r for r, won in zip(result.returns, result.successes, strict=True) if won]
    assert min(wins) > 0.0


@pytest.mark.sim
def test_a_top_grasp_does_not_pass_the_opening(eval_env: ResidualEnv) -> None:
    result, recorder = _pinned(eval_env, task.TOP_GRASP, task.UPRIGHT_PLACEMENT, episodes=2)
    assert result.success_rate == 0.0
    assert recorder.contact_steps > 0  # the hand runs into the cupboard's top
    assert max(result.returns) < 0.0


@pytest.mark.sim
def test_a_lying_placement_breaks_the_tilt_limit(eval_env: ResidualEnv) -> None:
    result, recorder = _pinned(eval_env, task.SIDE_GRASP, task.LYING_PLACEMENT, episodes=2)
    assert result.success_rate == 0.0
    assert recorder.max_tilt > task.PutBoxInCupboardEnv.tilt_limit
    assert max(result.returns) < 0.0


@pytest.mark.sim
def test_keypoints_follow_the_sim_after_unseeded_resets() -> None:
    """(How long a reset takes is measured by ``benchmarks/reset_time.py``, not here.)"""
    with make_env(TASK, 1, max_episode_steps=20) as env:
        env.reset(seed=0)
        for _ in range(3):  # the auto-resets of training are unseeded
            _, state = env.reset()
        frames = env.adapter.frames(state)
        box = state.object_pose("Box")[:, :3]
        bottom = frames["Box"].keypoint_world("bottom")
        top = frames["Box"].keypoint_world("top")
        assert torch.allclose(bottom[:, 2], torch.zeros(1), atol=2e-3)  # standing on the table
        assert torch.allclose(top[:, 2] - bottom[:, 2], torch.tensor([0.14]), atol=2e-3)
        assert torch.allclose((top + bottom) / 2, box, atol=1e-4)
        into = frames["Cupboard"].axis_world("insertion_axis")
        opening = frames["Cupboard"].keypoint_world("opening")
        inside = frames["Cupboard"].keypoint_world("inside")
        assert torch.allclose(inside - opening, into * 0.07, atol=1e-4)
        assert float(state["box_tilt"][0, 0]) < 0.01
        assert float(state["robot_cupboard_contact"][0, 0]) == 0.0
        assert float(state.success[0]) == 0.0


def test_its_long_horizon_sets_the_learners_discount() -> None:
    from lgrl.errors import InvalidOptionError
    from lgrl.train.config import TrainConfig

    assert get_adapter(TASK).profile().discount == 0.99
    resolved = TrainConfig(task=TASK).resolved()
    assert (resolved.discount, resolved.td3.gamma, resolved.ppo.gamma) == (0.99, 0.99, 0.99)
    # Its bonus outweighs what holding the box short of the shelf earns over that horizon.
    assert resolved.residual is not None
    assert resolved.residual.reward.success_bonus > 2.0 / (1.0 - 0.99)
    assert TrainConfig(task=TASK, discount=0.9).resolved().td3.gamma == 0.9
    # A task without one keeps each learner's own default.
    pick = TrainConfig(task="PickCube-v1").resolved()
    assert (pick.discount, pick.td3.gamma, pick.ppo.gamma) == (None, 0.95, 0.99)
    with pytest.raises(InvalidOptionError, match="discount"):
        TrainConfig(task=TASK, discount=1.5).resolved()


@pytest.mark.sim
def test_the_state_carries_the_tilt_and_contact_evaluate_measured() -> None:
    """Read from the step's info (``extra_info_keys``), they equal the env's own measurements."""
    import gymnasium as gym

    env = gym.make(TASK, obs_mode="state", control_mode="pd_ee_delta_pose", num_envs=1)
    try:
        env.reset(seed=4)
        base = env.unwrapped
        adapter = get_adapter(TASK)
        generator = torch.Generator().manual_seed(0)
        for _ in range(15):
            _, _, _, _, info = env.step(torch.rand(1, 7, generator=generator) * 2 - 1)
            state = adapter.read_state(base, info)
            contact = base.robot_cupboard_force() > base.contact_force_threshold
            assert torch.equal(state["robot_cupboard_contact"].reshape(-1), contact.float())
            assert torch.allclose(state["box_tilt"].reshape(-1), base.box_tilt())
    finally:
        env.close()
