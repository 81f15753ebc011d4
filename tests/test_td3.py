"""TD3: zero residual at init, update accounting, learning a 1-step task, exact save/load."""

from __future__ import annotations

import io

import pytest
import torch

from lgrl.rl import TD3Agent, TD3Config, make_agent

OBS, ACT = 3, 2
TARGET = torch.tensor([0.5, -0.3])


def small_config(**overrides: object) -> TD3Config:
    defaults: dict[str, object] = dict(
        batch_size=64,
        buffer_size=4096,
        learning_starts=128,
        hidden_sizes=(64, 64),
        actor_lr=1e-3,
        critic_lr=1e-3,
        actor_warmup_updates=0,
        residual_penalty=0.0,
    )
    defaults.update(overrides)
    return TD3Config(**defaults)  # type: ignore[arg-type]


def bandit_step(agent: TD3Agent, generator: torch.Generator, n: int = 16) -> None:
    """One step of a 1-step task: reward = -||a - a*||^2, every episode terminates."""
    obs = torch.randn(n, OBS, generator=generator)
    action = agent.act(obs)
    reward = -(action - TARGET).square().sum(-1)
    agent.observe(
        obs,
        action,
        reward,
        torch.randn(n, OBS, generator=generator),
        torch.ones(n, dtype=torch.bool),
        torch.zeros(n, dtype=torch.bool),
    )


def collect_and_learn(agent: TD3Agent, steps: int, seed: int = 0) -> None:
    generator = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        bandit_step(agent, generator)
        if agent.ready_to_update():
            agent.update()


def test_zero_residual_at_init_and_noise_on_the_residual() -> None:
    agent = TD3Agent(OBS, ACT, small_config())
    obs = torch.randn(4096, OBS)
    assert torch.equal(agent.act(obs, deterministic=True), torch.zeros(4096, ACT))
    noisy = agent.act(obs)
    assert noisy.abs().max() <= 1.0
    assert noisy.std().item() == pytest.approx(0.2, rel=0.05)
    assert agent.value(obs).shape == (4096,)


def test_learning_starts_and_update_counting() -> None:
    agent = TD3Agent(OBS, ACT, small_config(learning_starts=32, utd_ratio=0.25))
    generator = torch.Generator().manual_seed(0)
    bandit_step(agent, generator, n=16)
    assert not agent.ready_to_update()  # 16 < learning_starts
    bandit_step(agent, generator, n=16)  # 32 stored: 16 transitions count, 0.25 * 16 = 4 updates
    assert agent.ready_to_update()
    metrics = agent.update()
    assert metrics["train/grad_steps"] == 4.0
    assert agent.num_critic_updates == 4 and agent.num_actor_updates == 2  # policy_delay 2
    assert not agent.ready_to_update()
    # Fractional credit carries over: 0.25 * 2 = 0.5 per call, so an update every other call.
    ready = []
    for _ in range(4):
        bandit_step(agent, generator, n=2)
        ready.append(agent.ready_to_update())
        if ready[-1]:
            assert agent.update()["train/grad_steps"] == 1.0
    assert ready == [False, True, False, True]


def test_truncation_is_not_stored_as_terminal() -> None:
    agent = TD3Agent(OBS, ACT, small_config())
    obs = torch.randn(2, OBS)
    agent.observe(
        obs,
        agent.act(obs),
        torch.zeros(2),
        obs,
        torch.tensor([True, False]),
        torch.tensor([False, True]),
    )
    assert agent.buffer.terminated[:2].tolist() == [True, False]


def test_learns_a_one_step_task() -> None:
    agent = TD3Agent(OBS, ACT, small_config())
    collect_and_learn(agent, steps=60)
    assert agent.num_critic_updates > 500
    action = agent.act(torch.randn(256, OBS), deterministic=True)
    error = (action - TARGET).abs()
    assert error.mean().item() < 0.06 and error.max().item() < 0.25


def save_and_load(state: dict) -> dict:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


def test_exact_round_trip_with_buffer() -> None:
    config = small_config(learning_starts=64, normalize_obs=True)
    agent = TD3Agent(OBS, ACT, config)
    collect_and_learn(agent, steps=9)
    agent.update()  # odd number of critic updates so far is fine: the delay counter is restored
    clone = TD3Agent(OBS, ACT, config)
    clone.load_state_dict(save_and_load(agent.state_dict(include_buffer=True)))

    obs = torch.randn(8, OBS)
    assert torch.equal(agent.act(obs), clone.act(obs))  # same noise stream
    assert torch.equal(agent.value(obs), clone.value(obs))
    collect_and_learn(agent, steps=2, seed=5)
    collect_and_learn(clone, steps=2, seed=5)
    assert agent.update() == clone.update()
    for name in ("actor", "critic", "actor_target", "critic_target"):
        for p, q in zip(
            getattr(agent, name).parameters(), getattr(clone, name).parameters(), strict=True
        ):
            assert torch.equal(p, q)


def test_checkpoint_without_buffer() -> None:
    agent = TD3Agent(OBS, ACT, small_config())
    collect_and_learn(agent, steps=12)
    state = agent.state_dict()
    assert "buffer" not in state
    assert "buffer" in agent.state_dict(include_buffer=True)
    clone = TD3Agent(OBS, ACT, small_config())
    clone.load_state_dict(save_and_load(state))
    assert len(clone.buffer) == 0
    obs = torch.randn(5, OBS)
    assert torch.equal(agent.act(obs, deterministic=True), clone.act(obs, deterministic=True))
    assert not clone.ready_to_update()


def test_same_seed_same_run_other_seed_differs() -> None:
    runs = []
    for seed in (0, 0, 1):
        agent = TD3Agent(OBS, ACT, small_config(seed=seed))
        collect_and_learn(agent, steps=10)
        runs.append(agent.act(torch.ones(1, OBS)))
    assert torch.equal(runs[0], runs[1])
    assert not torch.equal(runs[0], runs[2])


def test_refuses_bad_shapes_and_foreign_checkpoints() -> None:
    agent = make_agent("td3", OBS, ACT, small_config())
    with pytest.raises(ValueError, match=r"obs must be \(N, 3\)"):
        agent.act(torch.zeros(2, 4))
    with pytest.raises(ValueError, match="reward"):
        flags = torch.zeros(2, dtype=torch.bool)
        obs = torch.zeros(2, OBS)
        agent.observe(obs, torch.zeros(2, ACT), torch.zeros(2, 1), obs, flags, flags)
    with pytest.raises(ValueError, match="checkpoint is for"):
        TD3Agent(OBS + 1, ACT, small_config()).load_state_dict(agent.state_dict())
    with pytest.raises(RuntimeError):
        agent.update()


def test_actor_waits_for_the_critic() -> None:
    """Critic-only warm-up: the residual stays exactly zero until actor_warmup_updates."""
    agent = TD3Agent(OBS, ACT, small_config(actor_warmup_updates=400))
    obs = torch.randn(32, OBS)
    collect_and_learn(agent, 20)
    assert 0 < agent.num_critic_updates <= 400
    assert agent.num_actor_updates == 0
    assert torch.equal(agent.act(obs, deterministic=True), torch.zeros(32, ACT))
    collect_and_learn(agent, 30)
    assert agent.num_critic_updates > 400 and agent.num_actor_updates > 0


def test_residual_penalty_pulls_an_unrewarded_residual_to_zero() -> None:
    agent = TD3Agent(OBS, ACT, small_config(residual_penalty=1.0, actor_lr=3e-3))
    last = [m for m in agent.actor.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        last.bias.fill_(0.5)
    obs = torch.randn(64, OBS)
    start = agent.act(obs, deterministic=True).abs().mean().item()
    generator = torch.Generator().manual_seed(1)
    for _ in range(60):  # reward is 0 whatever the action: only the penalty moves the actor
        o = torch.randn(16, OBS, generator=generator)
        a = agent.act(o)
        ones = torch.ones(16, dtype=torch.bool)
        agent.observe(o, a, torch.zeros(16), o, ones, ~ones)
        while agent.ready_to_update():
            agent.update()
    assert agent.act(obs, deterministic=True).abs().mean().item() < 0.5 * start


def test_the_residual_penalty_leaves_the_gripper_free(monkeypatch: pytest.MonkeyPatch) -> None:
    """Only the motion dimensions are pulled towards zero: the gripper's residual acts only where
    the plan lets the policy release, and a penalty there undoes a learned release."""
    agent = TD3Agent(4, 7, small_config(residual_penalty=1.0, zero_init_actor=False))
    obs = torch.randn(16, 4)
    monkeypatch.setattr(agent.critic, "q1_value", lambda o, a: torch.zeros(o.shape[0]))
    with torch.no_grad():
        residual = agent.actor(obs)
    loss = agent._actor_step(obs, obs)
    assert torch.isclose(loss, residual[:, :6].pow(2).sum(-1).mean())


def test_held_episode_noise_stays_until_that_envs_episode_ends() -> None:
    agent = TD3Agent(OBS, ACT, small_config(exploration_noise=0.0, episode_noise=0.3))
    obs = torch.zeros(2, OBS)
    first, again = agent.act(obs), agent.act(obs)
    assert torch.equal(first, again) and first.abs().sum() > 0  # the actor is 0: all noise
    agent.observe(
        obs, first, torch.zeros(2), obs, torch.tensor([True, False]), torch.tensor([False, False])
    )
    after = agent.act(obs)
    assert not torch.equal(after[0], first[0])  # env 0 started a new episode: a new draw
    assert torch.equal(after[1], first[1])
    # In a share 0 of the episodes nothing is held.
    none = TD3Agent(OBS, ACT, small_config(exploration_noise=0.0, episode_noise=0.3,
                                            episode_noise_fraction=0.0))  # fmt: skip
    assert torch.equal(none.act(obs), torch.zeros(2, ACT))


class _Critic(torch.nn.Module):
    """Twin critics of a fixed landscape: Q = -||a - best||^2 for both."""

    def __init__(self, best: torch.Tensor):
        super().__init__()
        self.best = best

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, ...]:
        q = -(action - self.best).square().sum(-1)
        return q, q

    def q1_value(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.forward(obs, action)[0]


@pytest.mark.parametrize("gate", [True, False])
def test_the_critic_gate_keeps_the_base_action_where_the_residual_is_worth_less(
    gate: bool,
) -> None:
    agent = TD3Agent(OBS, ACT, small_config(gate_residual=gate))
    torch.nn.init.constant_(agent.actor.net[-1].bias, 0.5)  # the actor outputs tanh(0.5) always
    agent.num_actor_updates = 1
    residual = torch.tanh(torch.tensor(0.5))
    obs = torch.zeros(1, OBS)
    agent.critic = _Critic(torch.tensor([0.0, 0.0]))  # type: ignore[assignment]
    gated = agent.act(obs, deterministic=True)
    assert torch.equal(gated, torch.zeros(1, ACT)) if gate else torch.allclose(gated, residual)
    agent.critic = _Critic(torch.tensor([1.0, 1.0]))  # type: ignore[assignment]
    torch.testing.assert_close(agent.act(obs, deterministic=True), residual.expand(1, ACT))


def test_held_noise_is_drawn_again_where_the_segment_changes() -> None:
    agent = TD3Agent(OBS, ACT, small_config(exploration_noise=0.0, episode_noise=0.3))
    agent.segment_of = lambda obs: obs[:, 0].long()
    obs = torch.zeros(2, OBS)
    first = agent.act(obs)
    obs[1, 0] = 1.0  # env 1 moved on to the next plan step
    after = agent.act(obs)
    assert torch.equal(after[0], first[0]) and not torch.equal(after[1], first[1])


def test_the_penalty_leaves_a_free_entry_free_only_where_it_acts() -> None:
    agent = TD3Agent(OBS, ACT, small_config(unpenalized_dims=(1,)))
    obs = torch.tensor([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    assert agent._penalty_free(obs).tolist() == [[False, True], [False, True]]
    agent.acting_of = lambda o: torch.stack([o[:, 0] >= 0, o[:, 0] > 0.5], dim=-1)
    assert agent._penalty_free(obs).tolist() == [[False, False], [False, True]]
