"""PPO: zero mean residual at init, act/observe protocol, truncation bootstrap, learning a bandit,
exact save/load."""

from __future__ import annotations

import io
import math

import pytest
import torch

from lgrl.rl import PPOAgent, PPOConfig

OBS, ACT = 3, 2
TARGET = torch.tensor([0.5, -0.3])


def small_config(**overrides: object) -> PPOConfig:
    defaults: dict[str, object] = dict(
        num_steps=8,
        hidden_sizes=(64, 64),
        learning_rate=3e-3,
        log_std_init=-1.0,
        value_warmup_updates=0,
        residual_penalty=0.0,
        target_kl=None,
    )
    defaults.update(overrides)
    return PPOConfig(**defaults)  # type: ignore[arg-type]


def bandit_step(agent: PPOAgent, generator: torch.Generator, n: int = 32) -> None:
    """One step of a 1-step task: reward = -||a - a*||^2 on the clipped action; always terminal."""
    obs = torch.randn(n, OBS, generator=generator)
    action = agent.act(obs)
    reward = -(action - TARGET).square().sum(-1)
    done = torch.ones(n, dtype=torch.bool)
    agent.observe(obs, action, reward, torch.randn(n, OBS, generator=generator), done, ~done)


def run(agent: PPOAgent, steps: int, seed: int = 0) -> list[dict[str, float]]:
    generator = torch.Generator().manual_seed(seed)
    metrics = []
    for _ in range(steps):
        bandit_step(agent, generator)
        if agent.ready_to_update():
            metrics.append(agent.update())
    return metrics


def test_zero_mean_residual_at_init() -> None:
    agent = PPOAgent(OBS, ACT, small_config())
    obs = torch.randn(4096, OBS) * 5
    assert torch.equal(agent.act(obs, deterministic=True), torch.zeros(4096, ACT))
    sample = agent.act(obs)
    assert sample.mean().abs().item() < 0.02
    assert sample.std().item() == pytest.approx(math.exp(-1.0), rel=0.05)
    assert agent.value(obs).shape == (4096,)


def test_stores_the_unclipped_sample_and_needs_act_before_observe() -> None:
    agent = PPOAgent(OBS, ACT, small_config(log_std_init=1.0))
    obs = torch.randn(64, OBS)
    flags = torch.zeros(64, dtype=torch.bool)
    with pytest.raises(RuntimeError, match="must follow act"):
        agent.observe(obs, torch.zeros(64, ACT), torch.zeros(64), obs, flags, flags)
    action = agent.act(obs)
    agent.act(obs, deterministic=True)  # evaluation and value() leave the cache alone
    agent.value(obs)
    agent.observe(obs, action, torch.zeros(64), obs, flags, flags)
    stored = agent.rollout.actions[0]
    assert stored.abs().max() > 1.0
    assert torch.equal(stored.clamp(-1, 1), action)
    with pytest.raises(RuntimeError, match="must follow act"):  # the cache is used once
        agent.observe(obs, action, torch.zeros(64), obs, flags, flags)


def test_truncation_bootstraps_from_the_final_obs() -> None:
    config = small_config(num_steps=1, gamma=0.9)
    agent = PPOAgent(OBS, ACT, config)
    obs, final_obs = torch.randn(3, OBS), torch.randn(3, OBS)
    value_final = agent.value(final_obs)
    value_obs = agent.value(obs)
    action = agent.act(obs)
    terminated = torch.tensor([True, False, False])
    truncated = torch.tensor([False, True, False])
    agent.observe(obs, action, torch.ones(3), final_obs, terminated, truncated)
    advantages, returns = agent.advantages()
    expected = torch.tensor([1.0, 1.0 + 0.9 * value_final[1], 1.0 + 0.9 * value_final[2]])
    torch.testing.assert_close(returns[0], expected)
    torch.testing.assert_close(advantages[0], expected - value_obs)


def test_episode_boundary_cuts_the_advantage_recursion() -> None:
    agent = PPOAgent(OBS, ACT, small_config(num_steps=2, gamma=0.9, gae_lambda=1.0))
    obs = torch.randn(1, OBS)
    for truncated in (True, False):
        action = agent.act(obs)
        agent.observe(
            obs, action, torch.ones(1), obs, torch.tensor([False]), torch.tensor([truncated])
        )
    advantages, _ = agent.advantages()
    r = agent.rollout
    # Step 0 ended its episode (truncated): its advantage ignores step 1 despite lambda = 1.
    torch.testing.assert_close(advantages[0], 1.0 + 0.9 * r.next_values[0] - r.values[0])


def test_ready_after_num_steps_and_update_clears() -> None:
    agent = PPOAgent(OBS, ACT, small_config(num_steps=3))
    generator = torch.Generator().manual_seed(0)
    assert not agent.holds_experience()
    for _ in range(2):
        bandit_step(agent, generator)
        assert not agent.ready_to_update() and agent.holds_experience()
    with pytest.raises(RuntimeError, match="full rollout"):
        agent.update()
    bandit_step(agent, generator)
    assert agent.ready_to_update()
    metrics = agent.update()
    assert metrics["train/grad_steps"] == 10 * 4
    assert {"losses/policy_loss", "losses/value_loss", "losses/approx_kl"} <= set(metrics)
    assert not agent.ready_to_update() and agent.rollout.step == 0
    # Right after an update a checkpoint without the rollout loses nothing.
    assert not agent.holds_experience()


def test_learns_a_bandit() -> None:
    agent = PPOAgent(OBS, ACT, small_config())
    run(agent, steps=120)
    action = agent.act(torch.randn(256, OBS), deterministic=True)
    error = (action - TARGET).abs()
    assert error.mean().item() < 0.06 and error.max().item() < 0.25


def save_and_load(state: dict) -> dict:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


@pytest.mark.parametrize("mid_rollout", [False, True])
def test_exact_round_trip(mid_rollout: bool) -> None:
    config = small_config(num_steps=4)
    agent = PPOAgent(OBS, ACT, config)
    run(agent, steps=8 + (2 if mid_rollout else 0))
    clone = PPOAgent(OBS, ACT, config)
    clone.load_state_dict(save_and_load(agent.state_dict(include_buffer=mid_rollout)))
    obs = torch.randn(5, OBS)
    assert torch.equal(agent.value(obs), clone.value(obs))
    a, b = run(agent, steps=6, seed=3), run(clone, steps=6, seed=3)
    assert a == b and len(a) >= 1
    for p, q in zip(agent.policy.parameters(), clone.policy.parameters(), strict=True):
        assert torch.equal(p, q)
    assert torch.equal(agent.act(obs), clone.act(obs))


def test_same_seed_same_run() -> None:
    a, b = PPOAgent(OBS, ACT, small_config()), PPOAgent(OBS, ACT, small_config())
    assert run(a, steps=8) == run(b, steps=8)
    assert torch.equal(a.act(torch.ones(1, OBS)), b.act(torch.ones(1, OBS)))


def test_value_warmup_leaves_the_policy_untouched() -> None:
    agent = PPOAgent(OBS, ACT, small_config(value_warmup_updates=3))
    obs = torch.randn(64, OBS)
    run(agent, 3 * 8)
    assert agent.num_updates == 3
    assert torch.equal(agent.act(obs, deterministic=True), torch.zeros(64, ACT))
    run(agent, 8)
    assert not torch.equal(agent.act(obs, deterministic=True), torch.zeros(64, ACT))
