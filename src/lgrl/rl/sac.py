"""SAC (Haarnoja et al., 2018) with automatic entropy tuning, also configurable as RLPD (Ball et al.,
2023): a critic ensemble with a random-subset min target, LayerNorm critics, a high update-to-data
ratio and each batch drawn half from a demonstration buffer.

One agent serves three uses: the residual of LGRL (the default ``zero_init_mean`` makes the
deterministic residual tanh(mean) exactly 0 at init, and, as in TD3, no uniform-random warm-up), the
residual-free baselines (the same agent acting as the whole policy, usually with
``uniform_warmup`` and ``zero_init_mean=False``), and RLPD (``num_critics=10, critic_subset=2,
critic_layer_norm=True, actor_q="mean", offline_ratio=0.5, backup_entropy=False`` plus
:meth:`SACAgent.set_offline_buffer`, as :data:`lgrl.train.methods.RLPD_SAC` sets it; the paper's
``utd_ratio`` is 20 per env step, lgrl's default :data:`lgrl.train.methods.RLPD_UTD` is lower, and
``utd_ratio`` counts per transition, so divide it by the number of envs). Defaults are the SAC
paper's (``learning_starts``: CleanRL's) except ``zero_init_mean``, which serves the residual.

Gradient-step accounting is every off-policy agent's (:mod:`lgrl.rl.off_policy`): ``observe`` adds ``utd_ratio`` credits
per transition once the online buffer holds ``learning_starts``; ``update`` performs
``max(1, floor(credit))`` critic updates and keeps the fractional rest. The target networks follow
every critic update; the actor and the temperature every ``policy_delay``-th one, counted across
calls (1 = the SAC paper; RLPD sets it to its UTD ratio: the actor once per transition).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from lgrl.rl.buffers import Batch, ReplayBuffer
from lgrl.rl.networks import (
    QEnsemble,
    SquashedGaussianActor,
    freeze_,
    no_parameter_grads,
    soft_update_,
)
from lgrl.rl.off_policy import OffPolicyAgent, check_replay_config
from lgrl.rl.seeding import derive_seed, generator_state, seeded_torch, set_generator_state


@dataclass
class SACConfig:
    """Hyper-parameters of :class:`SACAgent`."""

    gamma: float = 0.99
    """discount factor (SAC paper)"""
    tau: float = 0.005
    """Polyak coefficient of the target critics, applied after every critic update"""
    actor_lr: float = 3e-4
    """Adam learning rate of the actor"""
    critic_lr: float = 3e-4
    """Adam learning rate of the critic ensemble"""
    alpha_lr: float = 3e-4
    """Adam learning rate of log(alpha) when ``autotune_alpha``"""
    batch_size: int = 256
    """transitions per gradient step (online and offline together)"""
    buffer_size: int = 1_000_000
    """online replay buffer capacity in transitions"""
    learning_starts: int = 5_000
    """online transitions stored before the first update (CleanRL's SAC default)"""
    uniform_warmup: bool = False
    """act uniformly at random in [-1, 1] until ``learning_starts`` transitions are stored (the
    usual plain-SAC warm-up); False keeps acting with the policy, which for the residual is the base
    policy plus the initial squashed noise, never random actions (a residual starts from the plan,
    LGRL paper Sec. IV-A)"""
    init_alpha: float = 1.0
    """entropy temperature at the start (softlearning, CleanRL and SB3 start at 1)"""
    autotune_alpha: bool = True
    """tune alpha so the policy's entropy tracks ``target_entropy``; False keeps ``init_alpha``"""
    target_entropy: float | None = None
    """entropy the tuning aims at; None = -act_dim (SAC paper)"""
    backup_entropy: bool = True
    """subtract alpha * log pi(a'|s') in the critic target (soft Q); False bootstraps the plain Q"""
    num_critics: int = 2
    """critic ensemble size: 2 = SAC's clipped double Q, 10 = RLPD"""
    critic_subset: int = 2
    """the target is the min over a random subset of this many target critics, drawn anew every
    update (RLPD: 2 of 10; with 2 of 2 it is SAC's min of both). ``value`` uses the first
    ``critic_subset`` members, a fixed subset, so the selector's scores do not jitter"""
    critic_layer_norm: bool = False
    """LayerNorm after every hidden layer of the critics (RLPD: True)"""
    actor_q: str = "min"
    """how the actor loss combines the ensemble: "min" over all members (SAC paper) or "mean"
    (RLPD, whose 10-member min would be far too pessimistic)"""
    policy_delay: int = 1
    """critic updates per actor and temperature update"""
    utd_ratio: float = 1.0
    """critic updates per stored transition (update-to-data ratio; RLPD: 20)"""
    offline_ratio: float = 0.0
    """share of every batch drawn from the buffer given to :meth:`SACAgent.set_offline_buffer`
    (RLPD: 0.5, "symmetric sampling"); 0 = plain SAC"""
    actor_warmup_updates: int = 0
    """critic updates before the actor's (and alpha's) first update; TD3's guard against an
    untrained critic pushing the residual off the base policy. 0 = the SAC paper"""
    zero_init_mean: bool = True
    """zero-initialise the actor's mean head: the deterministic residual is 0 at init"""
    hidden_sizes: tuple[int, ...] = (256, 256)
    """hidden layer widths of the actor and of each critic"""
    activation: str = "relu"
    """hidden activation (a key of ``lgrl.rl.networks.ACTIVATIONS``)"""
    normalize_obs: bool = False
    """normalise observations by running mean/std of the online observations (updated in
    ``observe``; both buffers keep raw observations)"""
    buffer_device: str | None = None
    """where the online replay buffer lives; None = the agent's device"""
    seed: int = 0
    """seed of the agent's own RNG streams: network init, action sampling, target subsets,
    buffer sampling"""

    def __post_init__(self) -> None:
        check_replay_config(self)
        if self.init_alpha <= 0:
            raise ValueError(f"init_alpha must be > 0, got {self.init_alpha}")
        if not 1 <= self.critic_subset <= self.num_critics:
            raise ValueError(
                f"critic_subset must be in [1, num_critics={self.num_critics}], "
                f"got {self.critic_subset}"
            )
        if not 0.0 <= self.offline_ratio <= 1.0:
            raise ValueError(f"offline_ratio must be in [0, 1], got {self.offline_ratio}")
        if self.actor_q not in ("min", "mean"):
            raise ValueError(f'actor_q must be "min" or "mean", got {self.actor_q!r}')

    @property
    def offline_batch_size(self) -> int:
        """Transitions of each batch that come from the offline buffer."""
        return round(self.batch_size * self.offline_ratio)


class SACAgent(OffPolicyAgent):
    """SAC on a residual (or whole) action in [-1, 1]; see the module docstring."""

    algo = "sac"

    config: SACConfig

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: SACConfig | None = None,
        device: torch.device | str = "cpu",
    ):
        self.config = c = config or SACConfig()
        self._setup(obs_dim, act_dim, device, c.seed, c.normalize_obs)
        # Built on the CPU under a private seed: the same seed gives the same weights on any device.
        with seeded_torch(derive_seed(c.seed, "sac/init")):
            actor = SquashedGaussianActor(
                obs_dim, act_dim, c.hidden_sizes, c.activation, c.zero_init_mean
            )
            critic = QEnsemble(
                obs_dim, act_dim, c.hidden_sizes, c.activation, c.num_critics, c.critic_layer_norm
            )
        self.actor = actor.to(self.device)
        self.critic = critic.to(self.device)
        self.critic_target = freeze_(copy.deepcopy(self.critic))
        self.log_alpha = torch.tensor(
            math.log(c.init_alpha), device=self.device, requires_grad=c.autotune_alpha
        )
        self.target_entropy = float(-act_dim if c.target_entropy is None else c.target_entropy)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=c.actor_lr)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=c.critic_lr)
        self.alpha_optimizer = torch.optim.Adam([self.log_alpha], lr=c.alpha_lr)
        buffer_device = torch.device(c.buffer_device) if c.buffer_device else self.device
        self.buffer = ReplayBuffer(
            c.buffer_size, obs_dim, act_dim, buffer_device, derive_seed(c.seed, "sac/buffer")
        )
        self.offline_buffer: ReplayBuffer | None = None
        self._pending_offline: tuple[int, Tensor] | None = None  # (size, RNG) from a checkpoint
        self.num_transitions = 0
        self.num_critic_updates = 0
        self.num_actor_updates = 0
        self._update_credit = 0.0
        self._last_actor_loss = math.nan
        self._last_alpha_loss = math.nan
        self._last_entropy = math.nan

    @property
    def alpha(self) -> float:
        """The current entropy temperature."""
        return float(self.log_alpha.exp().item())

    def set_offline_buffer(self, buffer: ReplayBuffer) -> None:
        """Draw ``offline_batch_size`` of every batch from ``buffer`` (RLPD's demonstrations).

        The buffer is the caller's (it is not checkpointed with the agent; reload it on resume):
        only its sampling RNG is, and a checkpoint loaded before this call hands it over here.
        """
        if self.config.offline_batch_size == 0:
            raise ValueError(
                "offline_ratio * batch_size is 0: the offline buffer would never be used"
            )
        if (buffer.obs_dim, buffer.act_dim) != (self.obs_dim, self.act_dim):
            raise ValueError(
                f"offline buffer is (obs_dim, act_dim) = {(buffer.obs_dim, buffer.act_dim)}, "
                f"the agent {(self.obs_dim, self.act_dim)}"
            )
        if len(buffer) == 0:
            raise ValueError("the offline buffer is empty")
        if self._pending_offline is not None:
            size, rng = self._pending_offline
            if len(buffer) != size:
                raise ValueError(
                    f"the checkpoint's offline buffer held {size} transitions, this one {len(buffer)}"
                )
            set_generator_state(buffer.generator, rng)
            self._pending_offline = None
        self.offline_buffer = buffer

    # Acting ---------------------------------------------------------------------------------------

    @torch.no_grad()
    def act(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        """tanh(mean) if ``deterministic``, else a sample of the squashed Gaussian (uniform in
        [-1, 1] before ``learning_starts`` when ``uniform_warmup``)."""
        x = self._normalize(self._obs(obs))
        if deterministic:
            return self.actor.deterministic(x)
        if self.config.uniform_warmup and len(self.buffer) < self.config.learning_starts:
            shape = (x.shape[0], self.act_dim)
            uniform = torch.rand(shape, generator=self._act_generator, device=self.device)
            return uniform.mul_(2.0).sub_(1.0)
        action, _ = self.actor.sample(x, self._act_generator)
        return action

    @torch.no_grad()
    def value(self, obs: Tensor) -> Tensor:
        """min over the first ``critic_subset`` critics of Q(s, tanh(mean(s))) (eq. 7): the
        policy's deterministic action, and a fixed subset, so no RNG is consumed."""
        x = self._normalize(self._obs(obs))
        q = self.critic(x, self.actor.deterministic(x))
        return q[: self.config.critic_subset].min(0).values

    # Learning -------------------------------------------------------------------------------------

    def update(self) -> dict[str, float]:
        """``max(1, floor(credit))`` critic updates (actor and alpha every ``policy_delay``-th)."""
        if self.config.offline_batch_size > 0 and self.offline_buffer is None:
            raise RuntimeError(
                "offline_ratio > 0 but no offline buffer: call set_offline_buffer() first"
            )
        steps = self._take_due_updates()
        critic_stats, actor_stats = [], None
        for _ in range(steps):
            stats, actor = self._gradient_step()
            critic_stats.append(stats)
            actor_stats = actor if actor is not None else actor_stats
        if actor_stats is not None:  # converted once per call: no device sync per gradient step
            self._last_actor_loss, self._last_alpha_loss, self._last_entropy = actor_stats.tolist()
        critic_loss, q, target_q = torch.stack(critic_stats).mean(0).tolist()
        return {
            "losses/critic_loss": critic_loss,
            "losses/actor_loss": self._last_actor_loss,
            "losses/alpha_loss": self._last_alpha_loss,
            "losses/alpha": self.alpha,
            "losses/entropy": self._last_entropy,
            "losses/q": q,
            "losses/target_q": target_q,
            "train/grad_steps": float(steps),
            "train/critic_updates": float(self.num_critic_updates),
            "train/actor_updates": float(self.num_actor_updates),
        }

    def sample_batch(self) -> Batch:
        """``batch_size`` transitions: ``offline_batch_size`` from the offline buffer (when one is
        set), the rest from the online buffer, offline rows first."""
        c = self.config
        n_off = c.offline_batch_size if self.offline_buffer is not None else 0
        online = self.buffer.sample(c.batch_size - n_off, self.device)
        if self.offline_buffer is None or n_off == 0:
            return online
        offline = self.offline_buffer.sample(n_off, self.device)
        return Batch(*(torch.cat(pair) for pair in zip(offline, online, strict=True)))

    def target_q(self, next_obs: Tensor, next_action: Tensor) -> tuple[Tensor, Tensor]:
        """min over a random subset of ``critic_subset`` target critics, and the subset drawn.

        Returns ((B,) values, (critic_subset,) member indices); draws from the update stream.
        """
        c = self.config
        members = torch.randperm(
            c.num_critics, generator=self._update_generator, device=self.device
        )
        subset = members[: c.critic_subset]
        every = c.critic_subset == c.num_critics  # the min over all needs no weight gather
        q = self.critic_target(next_obs, next_action, members=None if every else subset)
        return q.min(0).values, subset

    def _gradient_step(self) -> tuple[Tensor, Tensor | None]:
        """One critic update, and the actor's and alpha's when due: returns [critic loss, mean Q,
        mean target] and, after an actor update, [actor loss, alpha loss, entropy]."""
        c = self.config
        batch = self.sample_batch()
        obs, next_obs = self._normalize(batch.obs), self._normalize(batch.next_obs)
        with torch.no_grad():
            next_action, next_logp = self.actor.sample(next_obs, self._update_generator)
            next_q, _ = self.target_q(next_obs, next_action)
            if c.backup_entropy:
                next_q = next_q - self.log_alpha.exp() * next_logp
            target = batch.reward + (1.0 - batch.terminated) * c.gamma * next_q
        q = self.critic(obs, batch.action)  # (E, B)
        critic_loss = (q - target).square().mean(-1).sum()
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        self.num_critic_updates += 1
        actor_stats = None
        if (
            self.num_critic_updates % c.policy_delay == 0
            and self.num_critic_updates > c.actor_warmup_updates
        ):
            actor_stats = self._actor_step(obs)
        soft_update_(self.critic_target, self.critic, c.tau)
        return torch.stack([critic_loss.detach(), q.mean().detach(), target.mean()]), actor_stats

    def _actor_step(self, obs: Tensor) -> Tensor:
        """Maximise E[Q(s, a) - alpha log pi(a|s)], then move alpha towards the target entropy."""
        c = self.config
        action, logp = self.actor.sample(obs, self._update_generator)
        with no_parameter_grads(self.critic):
            q_all = self.critic(obs, action)
        q = q_all.min(0).values if c.actor_q == "min" else q_all.mean(0)
        alpha = self.log_alpha.exp().detach()
        actor_loss = (alpha * logp - q).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        self.num_actor_updates += 1
        logp = logp.detach()
        alpha_loss = torch.full((), math.nan, device=self.device)
        if c.autotune_alpha:
            # Gradient in log-space, d loss / d log(alpha) = entropy - target_entropy: alpha falls
            # while the policy's entropy (-log pi) is above the target and rises once it is below.
            loss = -(self.log_alpha * (logp + self.target_entropy)).mean()
            self.alpha_optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.alpha_optimizer.step()
            alpha_loss = loss.detach()
        return torch.stack([actor_loss.detach(), alpha_loss, -logp.mean()])

    # Checkpoints ----------------------------------------------------------------------------------

    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        state = self._common_state(self.config) | {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().cpu().clone(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "alpha_optimizer": self.alpha_optimizer.state_dict(),
            "counters": {
                "num_transitions": self.num_transitions,
                "num_critic_updates": self.num_critic_updates,
                "num_actor_updates": self.num_actor_updates,
                "update_credit": self._update_credit,
                "last_actor_loss": self._last_actor_loss,
                "last_alpha_loss": self._last_alpha_loss,
                "last_entropy": self._last_entropy,
            },
        }
        if self.offline_buffer is not None:
            state["offline"] = {
                "size": len(self.offline_buffer),
                "generator": generator_state(self.offline_buffer.generator),
            }
        if include_buffer:
            state["buffer"] = self.buffer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore everything; the replay buffer only if the checkpoint has one (else kept as is).

        The offline buffer's sampling RNG is restored into the one already set, or into the next
        :meth:`set_offline_buffer` call; a checkpoint of a run with another offline buffer size is
        refused.
        """
        self._load_common_state(state)
        for name in ("actor", "critic", "critic_target"):
            getattr(self, name).load_state_dict(state[name])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.alpha_optimizer.load_state_dict(state["alpha_optimizer"])
        counters = state["counters"]
        self.num_transitions = int(counters["num_transitions"])
        self.num_critic_updates = int(counters["num_critic_updates"])
        self.num_actor_updates = int(counters["num_actor_updates"])
        self._update_credit = float(counters["update_credit"])
        self._last_actor_loss = float(counters["last_actor_loss"])
        self._last_alpha_loss = float(counters["last_alpha_loss"])
        self._last_entropy = float(counters["last_entropy"])
        if "offline" in state:
            self._pending_offline = (int(state["offline"]["size"]), state["offline"]["generator"])
            if self.offline_buffer is not None:
                self.set_offline_buffer(self.offline_buffer)
        if "buffer" in state:
            self.buffer.load_state_dict(state["buffer"])
