"""The gymnasium view of the residual env: spaces, the reset/step contract around auto-reset,
the selector at work, gymnasium's and SB3's env checkers, and SB3 learning on it."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from lgrl.errors import InvalidOptionError, UnknownTaskError
from lgrl.residual.gym_env import ResidualGymEnv, attach_sb3_critic

pytestmark = pytest.mark.sim

#: What gymnasium's check_env warns about on this env, and why that is right: the task's state
#: observation (positions, velocities) has no finite bounds, and the env is built directly, not
#: through gym.make, so it has no spec to re-make it from.
EXPECTED_WARNINGS = ("observation space minimum", "observation space maximum", "not having a spec")


@pytest.fixture(scope="module")
def pick() -> Iterator[ResidualGymEnv]:
    env = ResidualGymEnv("PickCube-v1")
    yield env
    env.close()


@pytest.fixture(scope="module")
def peg() -> Iterator[ResidualGymEnv]:
    """Two grasps for the first primitive: the selector scores them with the value function."""
    env = ResidualGymEnv("PegInsertionSide-v1", episode_steps=50)
    yield env
    env.close()


def primitive_of(env: ResidualGymEnv, obs: np.ndarray) -> int:
    """The primitive one-hot of an observation: task state, goal (7), then the primitive."""
    start = env.residual.inner.obs_dim + 7
    return int(np.argmax(obs[start : start + env.residual.num_primitives + 1]))


def zero_episode(
    env: gym.Env[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, int, dict[str, Any], bool, bool, list[float]]:
    """Step a zero residual until the episode ends; (final obs, steps, last info, terminated,
    truncated, rewards)."""
    rewards = []
    for steps in range(1, 1000):
        obs, reward, terminated, truncated, info = env.step(np.zeros(7, np.float32))
        rewards.append(float(reward))
        if terminated or truncated:
            return obs, steps, info, terminated, truncated, rewards
    raise AssertionError("the episode never ended")


def test_spaces_and_shapes(pick: ResidualGymEnv) -> None:
    assert pick.action_space == gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
    assert pick.observation_space.shape == (pick.residual.obs_dim,)
    assert pick.residual.obs_dim == pick.residual.inner.obs_dim + 7 + 3 + 4 + 1
    obs, info = pick.reset(seed=0)
    assert obs.dtype == np.float32 and obs in pick.observation_space
    assert info["chosen"].shape == (2,) and info["chosen"].dtype == np.int64
    obs, reward, terminated, truncated, info = pick.step(pick.action_space.sample())
    assert obs.shape == (pick.residual.obs_dim,) and obs.dtype == np.float32
    assert isinstance(reward, float) and np.isfinite(reward)
    assert isinstance(terminated, bool) and isinstance(truncated, bool)
    assert set(info) == {"success", "is_success", "primitive", "chosen"}
    assert info["primitive"] == 0 and info["chosen"].tolist() == [0, 0]
    with pytest.raises(InvalidOptionError, match="7 values"):
        pick.step(np.zeros(6, np.float32))


def test_zero_residual_episodes_succeed_and_reset_keeps_the_auto_reset_obs(
    pick: ResidualGymEnv, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The base policy alone solves PickCube (LLM-only success 1.00): each zero-residual episode
    ends terminated on success; step returns the final obs, reset the kept next-episode obs."""
    from stable_baselines3.common.monitor import Monitor

    monitor = Monitor(pick, info_keywords=("is_success",))
    episodes_before = pick.selector.episodes
    monitor.reset(seed=0)
    for episode in range(2):
        final, steps, info, terminated, truncated, rewards = zero_episode(monitor)
        assert terminated and not truncated and steps < 30, (episode, steps)
        assert info["success"] and info["is_success"] and rewards[-1] > 0
        assert info["episode"]["l"] == steps and info["episode"]["is_success"]
        assert np.isclose(info["episode"]["r"], sum(rewards), rtol=1e-4)
        assert primitive_of(pick, final) == 1  # the obs that ended the episode: transporting
        with pytest.raises(gym.error.ResetNeeded):
            pick.step(np.zeros(7, np.float32))
        # The next reset must not touch the simulator: the batched env already reset it.
        with monkeypatch.context() as patch:
            for name in ("reset", "step", "step_async", "step_wait"):
                patch.setattr(pick.residual.inner, name, _refuse)
            obs, reset_info = monitor.reset()
        assert primitive_of(pick, obs) == 0 and reset_info["primitive"] == 0
        assert not np.allclose(obs, final)
        acting = torch.cat([pick.residual._raw_obs, pick.residual._plan_features], dim=-1)
        assert np.array_equal(obs, acting[0].numpy())  # what the next step acts on
    assert pick.selector.episodes == episodes_before + 2
    assert len(monitor.get_episode_lengths()) == 2


def _refuse(*args: object, **kwargs: object) -> None:
    raise AssertionError("reset() after an auto-reset touched the simulator")


#: PickCube's ``is_grasped`` flag in the observation (after qpos (9) and qvel (9)). ManiSkill 3.0.1
#: derives it from the contacts of the last physics step, and a reset does not step physics: the
#: first obs of an episode repeats the flag of the step before the reset.
IS_GRASPED = 18


def test_seeded_resets_are_reproducible(pick: ResidualGymEnv) -> None:
    first, _ = pick.reset(seed=123)
    again, _ = pick.reset(seed=123)
    assert np.array_equal(first, again)
    pick.step(np.ones(7, np.float32))  # another history before the same seed
    after_a_step, _ = pick.reset(seed=123)
    other, _ = pick.reset(seed=456)
    differs = np.flatnonzero(first != after_a_step)
    assert set(differs.tolist()) <= {IS_GRASPED}, differs
    assert not np.allclose(first, other)
    unseeded, _ = pick.reset()  # nothing kept from an auto-reset: a real, unseeded reset
    assert unseeded in pick.observation_space


def test_gymnasium_and_sb3_env_checkers_pass(pick: ResidualGymEnv) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(pick)
    unexpected = [str(w.message) for w in caught if not _expected(str(w.message))]
    assert not unexpected, unexpected
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(pick)
    assert not [str(w.message) for w in caught], "SB3's checker warned"


def _expected(message: str) -> bool:
    return any(part in message for part in EXPECTED_WARNINGS)


def test_the_selector_scores_alternatives_with_the_value_fn(peg: ResidualGymEnv) -> None:
    calls: list[tuple[int, ...]] = []

    def value(obs: torch.Tensor) -> torch.Tensor:
        calls.append(tuple(obs.shape))
        return torch.zeros(obs.shape[0])

    peg.value_fn = value
    c_before = peg.selector.c[0].clone()
    try:
        chosen = []
        for seed in (0, 1, 0, 1):
            obs, info = peg.reset(seed=seed)
            chosen.append((info["chosen"][0], obs.tobytes()))
    finally:
        peg.value_fn = None
    # Both grasps scored at once, at every episode start; each start decays a score (eq. 8).
    assert calls == [(2, peg.residual.obs_dim)] * 4
    assert float(peg.selector.c[0].sum()) < float(c_before.sum())
    # A seed fixes the episode start, the selector's draw included.
    assert chosen[0] == chosen[2] and chosen[1] == chosen[3]


def test_sb3_td3_learns_with_its_critic_choosing_the_grasp(peg: ResidualGymEnv) -> None:
    from stable_baselines3 import TD3

    model = TD3(
        "MlpPolicy",
        peg,
        learning_starts=100,
        batch_size=64,
        policy_kwargs={"net_arch": [64, 64]},
        seed=0,
    )
    assert attach_sb3_critic(peg, model) is peg
    critic = peg.value_fn
    assert critic is not None
    calls: list[tuple[tuple[int, ...], tuple[int, ...]]] = []

    def counted(obs: torch.Tensor) -> torch.Tensor:
        values = critic(obs)
        calls.append((tuple(obs.shape), tuple(values.shape)))
        return values

    peg.value_fn = counted
    episodes, outcomes = peg.selector.episodes, float(peg.selector.outcome_count[0].sum())
    try:
        model.learn(total_timesteps=300)
    finally:
        peg.value_fn = None
    finished = peg.selector.episodes - episodes
    assert finished >= 5  # 300 steps of 50-step episodes
    assert float(peg.selector.outcome_count[0].sum()) - outcomes == finished
    assert calls and all(c == ((2, peg.residual.obs_dim), (2,)) for c in calls)
    action, _ = model.predict(peg.observation_space.sample(), deterministic=True)
    assert action.shape == (7,) and np.all(np.abs(action) <= 1.0)

    obs = torch.as_tensor(np.stack([peg.observation_space.sample() for _ in range(4)]))
    with torch.no_grad():
        expected = model.critic.q1_forward(obs, model.actor(obs)).reshape(-1)
    assert torch.allclose(critic(obs), expected)


def test_sb3_sac_critic_and_vecnormalize(peg: ResidualGymEnv) -> None:
    """SAC's actor is taken deterministically; under VecNormalize the critic sees normalised obs."""
    from stable_baselines3 import SAC, TD3
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    obs = torch.as_tensor(np.stack([peg.observation_space.sample() for _ in range(3)]))
    sac = SAC("MlpPolicy", peg, policy_kwargs={"net_arch": [32, 32]}, seed=0)
    attach_sb3_critic(peg, sac)
    assert peg.value_fn is not None
    with torch.no_grad():
        expected = sac.critic.q1_forward(obs, sac.actor(obs, deterministic=True)).reshape(-1)
    assert torch.allclose(peg.value_fn(obs), expected)

    normalized_env = VecNormalize(DummyVecEnv([lambda: peg]), norm_reward=False)
    assert normalized_env.obs_rms is not None
    normalized_env.obs_rms.mean = np.full(peg.residual.obs_dim, 0.3)
    td3 = TD3("MlpPolicy", normalized_env, policy_kwargs={"net_arch": [32, 32]}, seed=0)
    attach_sb3_critic(peg, td3)
    assert peg.value_fn is not None
    x = torch.as_tensor(normalized_env.normalize_obs(obs.numpy()), dtype=torch.float32)
    with torch.no_grad():
        expected = td3.critic.q1_forward(x, td3.actor(x)).reshape(-1)
    assert torch.allclose(peg.value_fn(obs), expected)
    assert not torch.allclose(peg.value_fn(obs), td3.critic.q1_forward(obs, td3.actor(obs)))
    peg.value_fn = None


def test_bad_arguments_fail_before_a_simulator_starts() -> None:
    with pytest.raises(UnknownTaskError):
        ResidualGymEnv("NoSuchTask-v1")
    with pytest.raises(InvalidOptionError, match="render_mode"):
        ResidualGymEnv("PickCube-v1", render_mode="human")
    cartpole = gym.make("CartPole-v1")
    with pytest.raises(InvalidOptionError, match="ResidualGymEnv"):
        attach_sb3_critic(cartpole, object())  # type: ignore[arg-type]  # deliberately wrong
    cartpole.close()


def test_the_vector_env_shares_one_selector_and_reports_final_observations() -> None:
    from lgrl.residual.gym_env import ResidualVectorEnv

    calls: list[tuple[int, ...]] = []

    def value(obs: torch.Tensor) -> torch.Tensor:
        calls.append(tuple(obs.shape))
        return torch.zeros(obs.shape[0])

    env = ResidualVectorEnv("PegInsertionSide-v1", 2, episode_steps=20, value_fn=value)
    try:
        obs_dim = env.residual.obs_dim
        assert env.single_observation_space.shape == (obs_dim,)
        assert env.action_space.shape == (2, 7)
        obs, info = env.reset(seed=0)
        assert obs.shape == (2, obs_dim) and info["chosen"].shape == (2, 2)
        assert calls == [(4, obs_dim)]  # both grasps of both envs, in one call
        steps = 0
        while steps < 25:
            obs, reward, terminated, truncated, info = env.step(np.zeros((2, 7), np.float32))
            steps += 1
            assert reward.shape == (2,) and info["chosen"].shape == (2, 2)
            if (terminated | truncated).any():
                break
        assert steps == 20 and truncated.all() and not terminated.any()
        assert info["_final_observation"].all() and env.selector.episodes == 2
        assert float(env.selector.outcome_count[0].sum()) == 2.0
        for i in range(2):
            final = info["final_observation"][i]
            assert final.shape == (obs_dim,) and not np.allclose(final, obs[i])
            assert set(info["final_info"][i]) == {"success", "is_success", "chosen"}
        acting = torch.cat([env.residual._raw_obs, env.residual._plan_features], dim=-1)
        assert np.array_equal(obs, acting.numpy())  # obs: the new episodes' first observations
        assert calls[-1] == (4, obs_dim)  # the new episodes chose their grasps too
        with pytest.raises(InvalidOptionError, match="seeds"):
            env.reset(seed=[3, 5])
    finally:
        env.close()
