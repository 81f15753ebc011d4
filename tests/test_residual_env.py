"""The residual env on the real simulator: dimensions, zero residual = base policy, affordance choice."""

from __future__ import annotations

import pytest
import torch

from lgrl.envs.batched import make_env
from lgrl.planning.store import load_plan
from lgrl.residual.env import ResidualEnv
from lgrl.selector import AffordanceSelector, SelectorConfig

pytestmark = pytest.mark.sim


def test_zero_residual_applies_the_base_action_and_observation_layout() -> None:
    plan = load_plan("PickCube-v1")
    with ResidualEnv(make_env("PickCube-v1", 1, max_episode_steps=30), plan) as env:
        obs, _ = env.reset(seed=0)
        assert obs.shape == (1, env.inner.obs_dim + 7 + 3 + 4 + 1)
        base = env._base_action.clone()
        out = env.step(torch.zeros(1, 7))
        assert out.reward.shape == (1,) and torch.isfinite(out.reward).all()
        assert out.info["primitive"].tolist() == [0] and out.info["chosen"].shape == (1, 2)
        assert out.info["success"].dtype == torch.bool
        # The goal in the observation is the pick goal: the cube's centre.
        goal = out.obs[0, env.inner.obs_dim : env.inner.obs_dim + 3]
        cube = out.state.object_pose("Cube")[0, :3]
        assert torch.allclose(goal, cube, atol=0.01)
        assert base.abs().max() <= 1.0


def test_the_critic_chooses_the_pick_alternative() -> None:
    """With a value function that prefers grasping near the peg's end, evaluation picks it (once
    both grasps have training outcomes that the evaluation rule accepts)."""
    plan = load_plan("PegInsertionSide-v1")
    descriptions = [a.description for a in plan.primitives[0].alternatives]
    assert len(descriptions) == 2
    inner = make_env("PegInsertionSide-v1", 1, max_episode_steps=75)
    selector = AffordanceSelector([2, 1], SelectorConfig(warmup_episodes=0, eval_min_episodes=1))
    # Both grasps ended a training episode with success: the evaluation rule trusts the critic.
    selector.record_outcomes(torch.tensor([[0, 0], [1, 0]]), torch.tensor([True, True]))
    with ResidualEnv(inner, plan, selector=selector, selection="evaluate") as env:
        obs_dim = inner.obs_dim
        _, state = env.reset(seed=0)
        end = env.adapter.frames(state)["Peg"].keypoint_world("near_end")

        def prefers_end(obs: torch.Tensor) -> torch.Tensor:
            return -(obs[:, obs_dim : obs_dim + 3] - end).norm(dim=-1)

        env.value_fn = prefers_end
        env.reset(seed=0)
        chosen = int(env.executor.chosen[0, 0])
        goal = env.executor.goal[0, :3]
        assert (goal - end[0]).norm() < 1e-4, f"chose {descriptions[chosen]!r}"


def test_a_fixed_alternative_bypasses_the_selector() -> None:
    plan = load_plan("PegInsertionSide-v1")
    with ResidualEnv(make_env("PegInsertionSide-v1", 1), plan, selection="train") as env:
        c_before = [c.clone() for c in env.selector.c]
        for fixed in (1, 0, 1):
            env.fixed_alternatives = {0: fixed}
            env.reset(seed=fixed)
            assert int(env.executor.chosen[0, 0]) == fixed
        assert all(torch.equal(a, b) for a, b in zip(c_before, env.selector.c, strict=True))


def test_llm_only_episodes_take_each_pick_equally_often() -> None:
    """Uniform choices are dealt per episode: 4 episodes of a 2-grasp plan take each grasp twice."""
    plan = load_plan("PegInsertionSide-v1")
    with ResidualEnv(make_env("PegInsertionSide-v1", 1, max_episode_steps=2), plan) as env:
        env.selection = "uniform"
        env.reset(seed=3)
        picks = [int(env.executor.chosen[0, 0])]
        for _ in range(3 * 2):
            out = env.step(torch.zeros(1, 7))
            if out.done.any():
                picks.append(int(env.executor.chosen[0, 0]))
        assert sorted(picks) == [0, 0, 1, 1]


def test_a_driver_of_its_own_still_lets_evaluation_trust_the_critic() -> None:
    """The residual env keeps the selector's books itself (warm-up count and the training outcomes
    the evaluation rule needs): a plain loop over it, without lgrl's trainer, is enough."""
    plan = load_plan("PegInsertionSide-v1")
    config = SelectorConfig(warmup_episodes=0, eval_min_episodes=3)
    selector = AffordanceSelector([2, 1], config, seed=0)
    inner = make_env("PegInsertionSide-v1", 1, max_episode_steps=2)
    with ResidualEnv(inner, plan, selector=selector, selection="train") as env:
        env.reset(seed=0)
        episodes = 0
        while not selector.trusted(0):
            out = env.step(torch.zeros(1, 7))
            assert out.episode_success.dtype == torch.bool
            episodes += int(out.done.sum())
            assert episodes <= 40, "the selector never trusted the critic"
        assert selector.episodes == episodes
        assert float(selector.outcome_count[0].sum()) == episodes
        # Now evaluation follows the critic, not the episode's uniform draw: with a critic that
        # prefers the near-end grasp, both seeds take it (uniform draws would alternate).
        env.selection = "evaluate"
        obs_dim = inner.obs_dim
        for seed in (1, 2):
            env.value_fn = None
            _, state = env.reset(seed=seed)
            end = env.adapter.frames(state)["Peg"].keypoint_world("near_end")
            env.value_fn = lambda obs, end=end: -(obs[:, obs_dim : obs_dim + 3] - end).norm(dim=-1)
            env.reset(seed=seed)
            assert (env.executor.goal[0, :3] - end[0]).norm() < 1e-4


@pytest.mark.parametrize("mode", ["goal", "action"])
def test_a_zero_residual_sends_exactly_the_base_action_in_either_mode(mode: str) -> None:
    import dataclasses

    plan = load_plan("PickCube-v1")
    inner = make_env("PickCube-v1", 1, max_episode_steps=12)
    config = dataclasses.replace(inner.adapter.profile().residual, mode=mode)
    with ResidualEnv(inner, plan, config) as env:
        sent: list[torch.Tensor] = []
        step_async = inner.step_async

        def record(action: torch.Tensor) -> None:
            sent.append(action.clone())
            step_async(action)

        inner.step_async = record  # type: ignore[method-assign]
        env.reset(seed=1)
        base = []
        for _ in range(12):
            base.append(env._base_action.clone())
            env.step(torch.zeros(1, 7))
        assert all(torch.equal(a, b.clamp(-1.0, 1.0)) for a, b in zip(sent, base, strict=True))


def test_the_gripper_residual_acts_only_where_the_policy_may_release() -> None:
    from lgrl.primitives.base import Phase

    plan = load_plan("StackCube-v1")  # pick, then transport with PLACE (a guarded descent)
    with ResidualEnv(make_env("StackCube-v1", 1, max_episode_steps=5), plan) as env:
        obs, _ = env.reset(seed=0)
        acting = env.acting_of(obs)
        assert acting[0, :6].all() and not acting[0, 6]  # the pick's first phase
        start = env.inner.obs_dim + 7
        placing = obs.clone()
        placing[:, start : start + env.num_primitives + 1] = 0.0
        placing[:, start + 1] = 1.0  # step 2: the transport
        phases = start + env.num_primitives + 1
        placing[:, phases : phases + 4] = 0.0
        placing[:, phases + int(Phase.APPROACH)] = 1.0
        assert env.acting_of(placing)[0, 6]
        assert int(env.plan_step_of(placing)[0]) == 1
