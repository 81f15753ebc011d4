"""SAC: actions, seeding, update accounting, entropy tuning, the RLPD ensemble and offline share,
exact save/load, and learning a 1-step task."""

from __future__ import annotations

import io
from collections.abc import Iterator
from typing import Any

import pytest
import torch
from torch import Tensor

from lgrl.rl.buffers import ReplayBuffer
from lgrl.rl.networks import LOG_STD_MAX, LOG_STD_MIN, QEnsemble, SquashedGaussianActor
from lgrl.rl.sac import SACAgent, SACConfig
from lgrl.rl.td3 import TD3Agent, TD3Config

OBS, ACT = 3, 2
TARGET = torch.tensor([0.5, -0.3])


@pytest.fixture(autouse=True, scope="module")
def one_thread() -> Iterator[None]:
    """Tiny networks run faster (and far steadier on a busy machine) on one thread."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def small_config(**overrides: Any) -> SACConfig:
    defaults: dict[str, Any] = dict(
        batch_size=64,
        buffer_size=4096,
        learning_starts=128,
        hidden_sizes=(64, 64),
        actor_lr=1e-3,
        critic_lr=1e-3,
        alpha_lr=1e-3,
    )
    defaults.update(overrides)
    return SACConfig(**defaults)


def bandit_step(agent: SACAgent, generator: torch.Generator, n: int = 16) -> None:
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


def collect_and_learn(agent: SACAgent, steps: int, seed: int = 0, n: int = 16) -> None:
    generator = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        bandit_step(agent, generator, n)
        if agent.ready_to_update():
            agent.update()


def offline_buffer(size: int = 500, reward: float = 7.0) -> ReplayBuffer:
    """A 'demonstration' buffer whose rewards mark its rows (the bandit's rewards are <= 0)."""
    buffer = ReplayBuffer(size, OBS, ACT, seed=3)
    generator = torch.Generator().manual_seed(11)
    buffer.add(
        torch.randn(size, OBS, generator=generator),
        torch.rand(size, ACT, generator=generator) * 2 - 1,
        torch.full((size,), reward),
        torch.randn(size, OBS, generator=generator),
        torch.ones(size, dtype=torch.bool),
    )
    return buffer


def save_and_load(state: dict[str, Any]) -> dict[str, Any]:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    loaded: dict[str, Any] = torch.load(buffer, weights_only=True)
    return loaded


def assert_same_parameters(a: torch.nn.Module, b: torch.nn.Module) -> None:
    for p, q in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.equal(p, q)


def test_actions_in_range_and_zero_mean_residual_at_init() -> None:
    agent = SACAgent(OBS, ACT, small_config())
    obs = torch.randn(4096, OBS)
    assert torch.equal(agent.act(obs, deterministic=True), torch.zeros(4096, ACT))
    sampled = agent.act(obs)
    assert sampled.shape == (4096, ACT)
    assert sampled.abs().max() <= 1.0
    assert 0.05 < sampled.std().item() < 0.6  # the squashed noise of the initial log-std head
    assert agent.value(obs).shape == (4096,)
    plain = SACAgent(OBS, ACT, small_config(zero_init_mean=False))
    assert plain.act(obs, deterministic=True).abs().min() > 0  # a plain policy's random init


def test_squashed_log_prob_is_the_change_of_variables() -> None:
    torch.manual_seed(0)  # the actor's initialisation and the observations
    actor = SquashedGaussianActor(OBS, ACT, (16,), "tanh", zero_init_mean=False)
    obs = torch.randn(512, OBS)
    generator = torch.Generator().manual_seed(0)
    action, logp = actor.sample(obs, generator)
    mean, log_std = actor(obs)
    # Inverting tanh from a float32 action loses the pre-squash value where |a| rounds near 1:
    # compare the samples whose every component is invertible.
    invertible = (action.abs() < 0.999).all(dim=-1)
    assert int(invertible.sum()) > 400
    u = torch.atanh(action.double())
    normal = torch.distributions.Normal(mean.double(), log_std.double().exp())
    expected = (normal.log_prob(u) - torch.log1p(-action.double().square())).sum(-1)
    assert torch.allclose(logp.double()[invertible], expected[invertible], atol=1e-3)
    assert bool(((log_std >= LOG_STD_MIN) & (log_std <= LOG_STD_MAX)).all())


def test_uniform_warmup_until_learning_starts() -> None:
    agent = SACAgent(OBS, ACT, small_config(uniform_warmup=True, learning_starts=64))
    obs = torch.randn(4096, OBS)
    uniform = agent.act(obs)
    assert uniform.abs().max() <= 1.0
    assert uniform.std().item() == pytest.approx(1 / 3**0.5, rel=0.05)  # U(-1, 1)
    generator = torch.Generator().manual_seed(0)
    for _ in range(4):  # 64 stored (no update yet): the initial policy acts from now on
        bandit_step(agent, generator)
    assert agent.act(obs).std().item() < 0.6


def test_deterministic_act_is_reproducible_and_draws_no_noise() -> None:
    agent = SACAgent(OBS, ACT, small_config(zero_init_mean=False))
    twin = SACAgent(OBS, ACT, small_config(zero_init_mean=False))
    obs = torch.randn(32, OBS)
    first = agent.act(obs, deterministic=True)
    assert torch.equal(first, agent.act(obs, deterministic=True))
    assert torch.equal(first, torch.tanh(agent.actor(obs)[0]))
    agent.value(obs)  # neither deterministic acting nor the value consumes the act stream
    assert torch.equal(agent.act(obs), twin.act(obs))
    assert not torch.equal(agent.act(obs), agent.act(obs))


def test_same_seed_same_first_update_other_seed_differs() -> None:
    metrics = []
    for seed in (0, 0, 1):
        agent = SACAgent(OBS, ACT, small_config(seed=seed))
        generator = torch.Generator().manual_seed(0)
        for _ in range(8):  # 128 transitions: exactly learning_starts
            bandit_step(agent, generator)
        assert agent.ready_to_update()
        metrics.append(agent.update())
    assert metrics[0] == metrics[1]
    assert metrics[0]["losses/critic_loss"] != metrics[2]["losses/critic_loss"]


def test_update_accounting_and_policy_delay() -> None:
    agent = SACAgent(OBS, ACT, small_config(learning_starts=32, utd_ratio=0.25, policy_delay=3))
    generator = torch.Generator().manual_seed(0)
    bandit_step(agent, generator)
    assert not agent.ready_to_update()  # 16 < learning_starts
    bandit_step(agent, generator)  # 32 stored: 0.25 * 16 = 4 updates
    assert agent.ready_to_update()
    metrics = agent.update()
    assert metrics["train/grad_steps"] == 4.0
    assert agent.num_critic_updates == 4 and agent.num_actor_updates == 1
    assert not agent.ready_to_update()
    ready = []
    for _ in range(4):  # 0.25 * 2 = 0.5 credit per call: an update every other call
        bandit_step(agent, generator, n=2)
        ready.append(agent.ready_to_update())
        if ready[-1]:
            assert agent.update()["train/grad_steps"] == 1.0
    assert ready == [False, True, False, True]
    assert agent.num_critic_updates == 6 and agent.num_actor_updates == 2


def test_entropy_tuning_moves_alpha_towards_the_target() -> None:
    alphas = {}
    # The initial policy's entropy is about -0.2 nats: far above -10 (alpha must fall) and below
    # 2 * log(2) = 1.39, the most a squashed policy on [-1, 1]^2 can have (alpha must rise).
    for target in (-10.0, 3.0):
        agent = SACAgent(OBS, ACT, small_config(target_entropy=target))
        collect_and_learn(agent, steps=12)
        alphas[target] = agent.alpha
    assert alphas[-10.0] < 0.95 and alphas[3.0] > 1.05
    fixed = SACAgent(OBS, ACT, small_config(autotune_alpha=False, init_alpha=0.2))
    collect_and_learn(fixed, steps=12)
    assert fixed.num_actor_updates > 0
    assert fixed.alpha == pytest.approx(0.2)
    assert SACAgent(OBS, ACT).target_entropy == -ACT


def test_ensemble_members_are_independent_and_seeded() -> None:
    agent = SACAgent(OBS, ACT, small_config(num_critics=4, critic_layer_norm=True))
    q = agent.critic(torch.randn(8, OBS), torch.rand(8, ACT))
    assert q.shape == (4, 8)
    assert len({tuple(row.tolist()) for row in q}) == 4  # four different functions
    again = SACAgent(OBS, ACT, small_config(num_critics=4, critic_layer_norm=True))
    assert_same_parameters(agent.critic, again.critic)
    # One stacked member behaves as a plain MLP with that member's weights.
    ensemble = QEnsemble(OBS, ACT, (5,), "relu", num_members=2)
    obs, act = torch.randn(6, OBS), torch.randn(6, ACT)
    x = torch.cat([obs, act], -1)
    w0, w1 = ensemble.weights
    b0, b1 = ensemble.biases
    expected = (torch.relu(x @ w0[1] + b0[1]) @ w1[1] + b1[1]).squeeze(-1)
    assert torch.allclose(ensemble(obs, act)[1], expected)
    # A subset runs only its members' weights (LayerNorm affine included), in the order asked.
    normed = QEnsemble(OBS, ACT, (5, 4), "relu", num_members=4, layer_norm=True)
    with torch.no_grad():
        for scale in normed.norm_scales:
            scale.uniform_(0.5, 2.0)
    members = torch.tensor([3, 1])
    assert torch.allclose(normed(obs, act, members=members), normed(obs, act)[members])


def test_target_is_the_min_over_a_random_subset() -> None:
    agent = SACAgent(OBS, ACT, small_config(num_critics=5, critic_subset=2))
    next_obs, next_action = torch.randn(16, OBS), torch.rand(16, ACT) * 2 - 1
    all_q = agent.critic_target(next_obs, next_action)
    subsets = set()
    for _ in range(30):
        target, subset = agent.target_q(next_obs, next_action)
        assert subset.shape == (2,) and len(set(subset.tolist())) == 2
        assert torch.equal(target, all_q[subset].min(0).values)
        subsets.add(tuple(sorted(subset.tolist())))
    assert len(subsets) > 3  # redrawn every call (10 possible pairs)

    seen: list[int] = []
    original = agent.target_q

    def spy(next_obs: Tensor, next_action: Tensor) -> tuple[Tensor, Tensor]:
        target, subset = original(next_obs, next_action)
        seen.append(subset.numel())
        return target, subset

    agent.target_q = spy  # type: ignore[method-assign]
    collect_and_learn(agent, steps=10)
    assert seen == [2] * agent.num_critic_updates and len(seen) > 0
    # value() scores with a fixed subset: the first critic_subset members, policy's mean action.
    obs = torch.randn(8, OBS)
    q = agent.critic(obs, agent.act(obs, deterministic=True))
    assert torch.equal(agent.value(obs), q[:2].min(0).values)


def test_offline_buffer_supplies_its_share_of_every_batch() -> None:
    config = small_config(offline_ratio=0.25)
    agent = SACAgent(OBS, ACT, config)
    assert config.offline_batch_size == 16
    with pytest.raises(RuntimeError, match="set_offline_buffer"):
        collect_and_learn(agent, steps=10)
    agent = SACAgent(OBS, ACT, config)
    agent.set_offline_buffer(offline_buffer(reward=7.0))
    collect_and_learn(agent, steps=8)  # online rewards are <= 0, offline ones are 7
    for _ in range(5):
        batch = agent.sample_batch()
        assert batch.obs.shape == (64, OBS)
        assert (batch.reward == 7.0).sum().item() == 16
        assert bool((batch.reward[:16] == 7.0).all())
    sizes: list[int] = []
    assert agent.offline_buffer is not None
    original = agent.offline_buffer.sample

    def spy(batch_size: int, device: torch.device | str | None = None) -> Any:
        sizes.append(batch_size)
        return original(batch_size, device)

    agent.offline_buffer.sample = spy  # type: ignore[method-assign]
    collect_and_learn(agent, steps=2)
    assert sizes == [16] * 32  # 2 steps x 16 transitions x utd 1: one draw per gradient step
    with pytest.raises(ValueError, match="never be used"):
        SACAgent(OBS, ACT, small_config()).set_offline_buffer(offline_buffer())


@pytest.mark.parametrize("offline", [False, True])
def test_round_trip_makes_the_next_update_identical(offline: bool) -> None:
    config = small_config(
        learning_starts=64,
        normalize_obs=True,
        num_critics=3,
        policy_delay=2,
        offline_ratio=0.5 if offline else 0.0,
    )
    agent = SACAgent(OBS, ACT, config)
    if offline:
        agent.set_offline_buffer(offline_buffer())
    collect_and_learn(agent, steps=7)
    agent.update()  # an odd critic update count: the delay counter must be restored
    state = save_and_load(agent.state_dict(include_buffer=True))
    clone = SACAgent(OBS, ACT, config)
    clone.load_state_dict(state)  # before set_offline_buffer: its RNG waits for the buffer
    if offline:
        clone.set_offline_buffer(offline_buffer())
    assert clone.alpha == agent.alpha != 1.0

    obs = torch.randn(8, OBS)
    assert torch.equal(agent.act(obs), clone.act(obs))  # same action-noise stream
    assert torch.equal(agent.value(obs), clone.value(obs))
    collect_and_learn(agent, steps=2, seed=5)
    collect_and_learn(clone, steps=2, seed=5)
    assert agent.update() == clone.update()
    for name in ("actor", "critic", "critic_target"):
        assert_same_parameters(getattr(agent, name), getattr(clone, name))
    assert agent.alpha == clone.alpha


def test_checkpoint_without_buffer_and_foreign_checkpoints() -> None:
    agent = SACAgent(OBS, ACT, small_config())
    collect_and_learn(agent, steps=10)
    state = agent.state_dict()
    assert "buffer" not in state
    clone = SACAgent(OBS, ACT, small_config())
    clone.load_state_dict(save_and_load(state))
    assert len(clone.buffer) == 0 and not clone.ready_to_update()
    obs = torch.randn(5, OBS)
    assert torch.equal(agent.act(obs, deterministic=True), clone.act(obs, deterministic=True))
    with pytest.raises(ValueError, match="checkpoint is for"):
        clone.load_state_dict(
            TD3Agent(OBS, ACT, TD3Config(buffer_size=8, learning_starts=0)).state_dict()
        )
    with pytest.raises(ValueError, match="checkpoint is for"):
        SACAgent(OBS + 1, ACT, small_config()).load_state_dict(state)


def test_refuses_bad_configs_and_inputs() -> None:
    with pytest.raises(ValueError, match="critic_subset"):
        SACConfig(num_critics=2, critic_subset=3)
    with pytest.raises(ValueError, match="offline_ratio"):
        SACConfig(offline_ratio=1.5)
    with pytest.raises(ValueError, match="actor_q"):
        SACConfig(actor_q="max")
    agent = SACAgent(OBS, ACT, small_config())
    with pytest.raises(ValueError, match=r"obs must be \(N, 3\)"):
        agent.act(torch.zeros(2, 4))
    with pytest.raises(RuntimeError):
        agent.update()


def test_learns_a_one_step_task() -> None:
    agent = SACAgent(OBS, ACT, small_config())
    collect_and_learn(agent, steps=70)
    assert agent.num_critic_updates == 70 * 16 - 128 + 16  # credit from the 128th transition on
    action = agent.act(torch.randn(256, OBS), deterministic=True)
    error = (action - TARGET).abs()  # 0.4 on average at init (the mean residual is 0)
    assert error.mean().item() < 0.06 and error.max().item() < 0.2
    assert agent.alpha < 0.6  # the entropy target (-2 nats) is below the initial policy's


def test_rlpd_configuration_learns_the_task_too() -> None:
    """10 LayerNorm critics, min of 2 for the target, the ensemble mean for the actor, UTD 4, and
    half of each batch from good demonstrations (actions at the target)."""
    config = small_config(
        num_critics=10,
        critic_layer_norm=True,
        actor_q="mean",
        utd_ratio=4,
        policy_delay=4,
        offline_ratio=0.5,
        hidden_sizes=(32, 32),
    )
    demos = ReplayBuffer(256, OBS, ACT, seed=1)
    obs = torch.randn(256, OBS)
    ones = torch.ones(256, dtype=torch.bool)
    demos.add(obs, TARGET.expand(256, ACT), torch.zeros(256), obs, ones)
    agent = SACAgent(OBS, ACT, config)
    agent.set_offline_buffer(demos)
    collect_and_learn(agent, steps=20)
    assert agent.num_actor_updates * 4 == agent.num_critic_updates > 800
    error = (agent.act(torch.randn(256, OBS), deterministic=True) - TARGET).abs()
    assert error.mean().item() < 0.12  # 0.4 at init


def _trained_parameters(agent: SACAgent | TD3Agent, updates: int = 6) -> Tensor:
    """The actor's and critic's parameters after a fixed stream of transitions and updates."""
    generator = torch.Generator().manual_seed(3)
    while agent.num_actor_updates < updates:
        obs, next_obs = torch.randn(2, 16, OBS, generator=generator)
        action = torch.rand(16, ACT, generator=generator) * 2 - 1
        no_ends = torch.zeros(2, 16, dtype=torch.bool)
        agent.observe(obs, action, torch.randn(16, generator=generator), next_obs, *no_ends)
        if agent.ready_to_update():
            agent.update()
    params = [*agent.actor.parameters(), *agent.critic.parameters()]
    return torch.cat([p.detach().flatten() for p in params])


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_the_actor_update_computes_no_critic_gradient_and_changes_no_result(
    algo: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The actor's loss backpropagates through the critic to the action only: the critic's own
    gradients are not computed (they were cleared before its next update anyway), so training
    is bit-for-bit what it was with them, and the critic stays trainable."""
    import contextlib

    import lgrl.rl.sac as sac_module
    import lgrl.rl.td3 as td3_module

    def make() -> SACAgent | TD3Agent:
        if algo == "sac":
            return SACAgent(OBS, ACT, small_config(num_critics=4, critic_layer_norm=True))
        return TD3Agent(OBS, ACT, TD3Config(batch_size=64, learning_starts=128))

    agent = make()
    trained = _trained_parameters(agent)
    agent.critic_optimizer.zero_grad(set_to_none=True)
    agent._actor_step(torch.randn(8, OBS))
    assert all(p.grad is None and p.requires_grad for p in agent.critic.parameters())
    assert any(p.grad is not None for p in agent.actor.parameters())

    for module in (sac_module, td3_module):  # the critic's gradients computed again
        monkeypatch.setattr(module, "no_parameter_grads", lambda _: contextlib.nullcontext())
    assert torch.equal(_trained_parameters(make()), trained)
