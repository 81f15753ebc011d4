"""TD3 (Fujimoto et al., 2018) for the residual action: twin critics, target policy smoothing,
delayed actor and target updates.

LGRL specifics: the actor's output layer is zero-initialised (a_re = 0 exactly at init) and
exploration noise is added to the residual, so before learning starts the agent *is* the LLM base
policy plus small noise, never uniform random actions (a residual starts from the plan). Defaults follow the
reference's ManiSkill TD3 *(ref)*: discount 0.95, exploration noise 0.2, 10k learning starts,
500k buffer, batch 256.

Two additions for a residual over a base policy, both off for TD3 from scratch:

- *Held exploration noise* (``episode_noise``): besides the white noise of each step, a noise drawn
  once per episode and env and held until that env's episode ends, in a share of the episodes. A
  goal residual needs it: white noise on a target averages out before the hand has moved, so it
  never explores a target displaced for the whole episode. Temporally correlated exploration
  noise is DDPG's (Lillicrap et al., 2016, Ornstein-Uhlenbeck noise); holding it for the episode is
  the limit of that correlation, as in per-episode parameter-space noise (Plappert et al., 2018).
- *A critic-gated residual* (``gate_residual``): the actor's residual is applied only where the
  twin critics' pessimistic value min(Q1, Q2) of it beats that of the zero residual, the base
  policy's own action; elsewhere the residual is 0 (plus the exploration noise in training). The
  critic decides between the policy and the base action as the Q-filter of Nair et al. (2018,
  "Overcoming Exploration in RL with Demonstrations") decides between the policy and a
  demonstration: an actor that has run ahead of its critic does not break a working base policy.

Gradient steps per ``update`` follow the update-to-data accounting of
:mod:`lgrl.rl.off_policy`. The actor and the target networks are updated every
``policy_delay``-th critic update, counted across calls.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor

from lgrl.rl.buffers import ReplayBuffer
from lgrl.rl.networks import (
    DeterministicActor,
    TwinQ,
    freeze_,
    no_parameter_grads,
    soft_update_,
)
from lgrl.rl.off_policy import OffPolicyAgent, check_replay_config
from lgrl.rl.seeding import (
    derive_seed,
    seeded_torch,
)


@dataclass
class TD3Config:
    """Hyper-parameters of :class:`TD3Agent`."""

    gamma: float = 0.95
    """discount factor *(ref)*"""
    tau: float = 0.005
    """Polyak coefficient of the target networks"""
    actor_lr: float = 1e-4
    """Adam learning rate of the actor; below the usual 3e-4 because Adam moves the zero-initialised
    residual head by ~lr per update whatever the gradient's size, and early critics are noisy"""
    critic_lr: float = 3e-4
    """Adam learning rate of the twin critics"""
    batch_size: int = 256
    """transitions per gradient step *(ref)*"""
    buffer_size: int = 500_000
    """replay buffer capacity in transitions *(ref)*"""
    learning_starts: int = 10_000
    """transitions stored before the first update *(ref)*; meanwhile actions are the actor's
    (zero residual at init) plus exploration noise, not uniform random actions"""
    exploration_noise: float = 0.2
    """std of the Gaussian noise added to the residual a_re when acting *(ref)*; the env scales the
    residual by lambda, so the noise on the final action is lambda times this"""
    episode_noise: float = 0.0
    """std of a Gaussian noise drawn once per episode and env and added to the residual, with
    the white ``exploration_noise``, until that env's episode ends (0 = none; see the module
    docstring)"""
    episode_noise_fraction: float = 1.0
    """share of the episodes that draw the held noise (the others hold zero)"""
    gate_residual: bool = True
    """apply the actor's residual only where min(Q1, Q2) of it beats that of the zero residual
    (the base policy's action); False acts with the actor's output everywhere (TD3 from scratch,
    where a zero action means nothing)"""
    policy_noise: float = 0.2
    """std of the target policy smoothing noise"""
    noise_clip: float = 0.5
    """the target policy smoothing noise is clipped to [-noise_clip, noise_clip]"""
    policy_delay: int = 2
    """critic updates per actor (and target network) update"""
    utd_ratio: float = 1.0
    """critic updates per stored transition (update-to-data ratio); see the module docstring"""
    actor_warmup_updates: int = 2_000
    """critic updates before the actor's first update: an untrained critic's gradients would push
    the residual away from the base policy before Q knows what the base policy is worth (the
    reference's collapse to 0 success from 10k to 20k steps)"""
    residual_penalty: float = 1.0
    """weight of mean(a_re^2) in the actor loss (Q is scale-normalised, as in TD3+BC): keeps the
    residual a correction of the base policy unless the critic finds a clear gain. 0.1 let the
    first actor updates halve PickCube's success in one of two runs (docs/benchmarks.md)"""
    unpenalized_dims: tuple[int, ...] = (6,)
    """action dimensions the residual penalty leaves free where they act (``Agent.acting_of``):
    the gripper (index 6 of ``pd_ee_delta_pose``), whose residual acts only where the plan lets
    the policy release (``ResidualConfig.release_authority``). Penalised there, a learned release
    decays back under its threshold (StackCube with the gpt4o plan: 0.75 success at 15k, 0 at
    25k); free where it acts on nothing, it drifts to a release a later phase obeys at once"""
    scale_free_actor_loss: bool = True
    """divide Q by its mean magnitude (above 1) in the actor loss, so ``residual_penalty`` means
    the same at any reward scale; False is TD3's plain -Q loss (Fujimoto et al., 2018)"""
    zero_init_actor: bool = True
    """zero-initialise the actor's output layer (a_re = 0 at init: the agent starts as the base
    policy); False is PyTorch's default init, TD3 from scratch"""
    uniform_warmup: bool = False
    """act uniformly at random in [-1, 1] until ``learning_starts`` transitions are stored (TD3's
    ``start_timesteps``, Fujimoto et al., 2018); False acts with the actor plus noise"""
    hidden_sizes: tuple[int, ...] = (256, 256)
    """hidden layer widths of the actor and of each critic"""
    activation: str = "relu"
    """hidden activation (a key of ``lgrl.rl.networks.ACTIVATIONS``)"""
    normalize_obs: bool = False
    """normalise observations by running mean/std (updated in ``observe``; the buffer keeps raw
    observations and batches are normalised with the current statistics)"""
    buffer_device: str | None = None
    """where the replay buffer lives; None = the agent's device ("cpu" keeps a big buffer in host
    memory on a GPU run)"""
    seed: int = 0
    """seed of the agent's own RNG streams: network init, exploration noise, smoothing noise,
    buffer sampling"""

    def __post_init__(self) -> None:
        check_replay_config(self)


class TD3Agent(OffPolicyAgent):
    """TD3 on a residual action; see the module docstring for how updates are counted."""

    algo = "td3"

    config: TD3Config

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: TD3Config | None = None,
        device: torch.device | str = "cpu",
    ):
        self.config = c = config or TD3Config()
        self._setup(obs_dim, act_dim, device, c.seed, c.normalize_obs)
        # Built on the CPU under a private seed: the same seed gives the same weights on any device.
        with seeded_torch(derive_seed(c.seed, "td3/init")):
            actor = DeterministicActor(
                obs_dim, act_dim, c.hidden_sizes, c.activation, c.zero_init_actor
            )
            critic = TwinQ(obs_dim, act_dim, c.hidden_sizes, c.activation)
        self.actor = actor.to(self.device)
        self.critic = critic.to(self.device)
        self.actor_target = freeze_(copy.deepcopy(self.actor))
        self.critic_target = freeze_(copy.deepcopy(self.critic))
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=c.actor_lr)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=c.critic_lr)
        buffer_device = torch.device(c.buffer_device) if c.buffer_device else self.device
        self.buffer = ReplayBuffer(
            c.buffer_size, obs_dim, act_dim, buffer_device, derive_seed(c.seed, "td3/buffer")
        )
        self.num_transitions = 0
        self.num_critic_updates = 0
        self.num_actor_updates = 0
        self._update_credit = 0.0
        free = [d for d in c.unpenalized_dims if d < act_dim]
        self._free_dims = torch.tensor(free, dtype=torch.long, device=self.device)
        self._last_actor_loss = math.nan
        #: (N, A) the held exploration noise of each env's current episode (made at first use).
        self._held_noise: Tensor | None = None
        self._segment: Tensor | None = None  # each env's segment when its noise was held

    # Acting ---------------------------------------------------------------------------------------

    @torch.no_grad()
    def act(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        """The (gated) actor output, plus N(0, exploration_noise) and the held episode noise
        unless ``deterministic``; clipped to [-1, 1]. Uniform in [-1, 1] before
        ``learning_starts`` when ``uniform_warmup``."""
        x = self._normalize(self._obs(obs))
        action = self._policy(x)
        if deterministic:
            return action
        if self.config.uniform_warmup and len(self.buffer) < self.config.learning_starts:
            uniform = torch.rand(action.shape, generator=self._act_generator, device=self.device)
            return uniform.mul_(2.0).sub_(1.0)
        noise = torch.randn(action.shape, generator=self._act_generator, device=self.device).mul_(
            self.config.exploration_noise
        )
        if self.config.episode_noise > 0:
            noise += self._episode_noise(action.shape, obs)
        return (action + noise).clamp_(-1.0, 1.0)

    @torch.no_grad()
    def value(self, obs: Tensor) -> Tensor:
        """Q1(s, pi(s)) with the deterministic (gated) actor (eq. 7)."""
        x = self._normalize(self._obs(obs))
        return self.critic.q1_value(x, self._policy(x))

    def _policy(self, x: Tensor) -> Tensor:
        """The actor's action on normalised observations, zeroed where the critic gate says the
        base policy's own action (a zero residual) is worth more; see the module docstring."""
        action = self.actor(x)
        if not self.config.gate_residual or self.num_actor_updates == 0:
            return action  # an actor that has not learned yet outputs its initial residual
        q_policy = torch.minimum(*self.critic(x, action))
        q_base = torch.minimum(*self.critic(x, torch.zeros_like(action)))
        return torch.where((q_policy > q_base).unsqueeze(-1), action, torch.zeros_like(action))

    def _episode_noise(self, shape: torch.Size, obs: Tensor) -> Tensor:
        """(N, A) the held noise of each env's episode segment: drawn for all envs at first use
        (and when the number of envs changes), then per env where its segment changes
        (``segment_of``: a goal residual's plan step, whose target is another) and in
        :meth:`observe` as episodes end."""
        segment = None if self.segment_of is None else self.segment_of(obs).to(self.device)
        if self._held_noise is None or self._held_noise.shape != shape:
            self._held_noise = self._draw_held_noise(shape[0], shape[1])
        elif segment is not None and self._segment is not None:
            moved = (segment != self._segment).nonzero().reshape(-1)
            if len(moved):
                self._held_noise[moved] = self._draw_held_noise(len(moved), shape[1])
        self._segment = segment
        return self._held_noise

    def _draw_held_noise(self, n: int, act_dim: int) -> Tensor:
        c = self.config
        g, d = self._act_generator, self.device
        noise = torch.randn(n, act_dim, generator=g, device=d).mul_(c.episode_noise)
        drawn = torch.rand(n, 1, generator=g, device=d) < c.episode_noise_fraction
        return noise * drawn

    def observe(
        self,
        obs: Tensor,
        action: Tensor,
        reward: Tensor,
        next_obs: Tensor,
        terminated: Tensor,
        truncated: Tensor,
    ) -> None:
        """Store the transitions; envs whose episode ended draw their next held noise."""
        super().observe(obs, action, reward, next_obs, terminated, truncated)
        held = self._held_noise
        if held is None:
            return
        ended = (terminated.bool() | truncated.bool()).reshape(-1).to(self.device)
        if ended.shape[0] == held.shape[0] and ended.any():
            rows = ended.nonzero().reshape(-1)
            held[rows] = self._draw_held_noise(len(rows), held.shape[1])

    # Learning -------------------------------------------------------------------------------------

    def update(self) -> dict[str, float]:
        """``max(1, floor(credit))`` critic updates (the actor every ``policy_delay``-th)."""
        steps = self._take_due_updates()
        critic_losses, q1s, q2s, targets, actor_losses = [], [], [], [], []
        for _ in range(steps):
            critic_loss, q1, q2, target, actor_loss = self._gradient_step()
            critic_losses.append(critic_loss)
            q1s.append(q1)
            q2s.append(q2)
            targets.append(target)
            if actor_loss is not None:
                actor_losses.append(actor_loss)
        if actor_losses:
            self._last_actor_loss = actor_losses[-1].item()

        def mean(xs: list[Tensor]) -> float:
            return torch.stack(xs).mean().item()

        return {
            "losses/critic_loss": mean(critic_losses),
            "losses/actor_loss": self._last_actor_loss,
            "losses/q1": mean(q1s),
            "losses/q2": mean(q2s),
            "losses/target_q": mean(targets),
            "train/grad_steps": float(steps),
            "train/critic_updates": float(self.num_critic_updates),
            "train/actor_updates": float(self.num_actor_updates),
        }

    def _gradient_step(self) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor | None]:
        c = self.config
        batch = self.buffer.sample(c.batch_size, self.device)
        obs, next_obs = self._normalize(batch.obs), self._normalize(batch.next_obs)
        with torch.no_grad():
            noise = torch.randn(
                batch.action.shape, generator=self._update_generator, device=self.device
            )
            noise = (noise * c.policy_noise).clamp(-c.noise_clip, c.noise_clip)
            next_action = (self.actor_target(next_obs) + noise).clamp(-1.0, 1.0)
            target_q1, target_q2 = self.critic_target(next_obs, next_action)
            bootstrap = (1.0 - batch.terminated) * c.gamma * torch.minimum(target_q1, target_q2)
            target = batch.reward + bootstrap
        q1, q2 = self.critic(obs, batch.action)
        critic_loss = F.mse_loss(q1, target) + F.mse_loss(q2, target)
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        self.num_critic_updates += 1

        actor_loss = None
        if self.num_critic_updates % c.policy_delay == 0:
            if self.num_critic_updates > c.actor_warmup_updates:
                actor_loss = self._actor_step(obs, batch.obs)
            soft_update_(self.actor_target, self.actor, c.tau)
            soft_update_(self.critic_target, self.critic, c.tau)
        return (
            critic_loss.detach(),
            q1.mean().detach(),
            q2.mean().detach(),
            target.mean(),
            actor_loss,
        )

    def _actor_step(self, obs: Tensor, raw_obs: Tensor | None = None) -> Tensor:
        """Deterministic policy gradient on Q1, scale-free, with a pull towards zero residual.

        Q is divided by its mean magnitude when that exceeds 1 (as in TD3+BC), so
        ``residual_penalty`` means the same whatever the reward scale (success bonuses make Q
        reach ~100); small Q is left as is rather than amplified.
        """
        c = self.config
        residual = self.actor(obs)
        with no_parameter_grads(self.critic):
            q = self.critic.q1_value(obs, residual)
        loss = -q.mean()
        if c.scale_free_actor_loss:
            loss = loss / q.abs().mean().detach().clamp_min(1.0)
        if c.residual_penalty:
            penalised = residual.pow(2)
            if len(self._free_dims):
                free = self._penalty_free(obs if raw_obs is None else raw_obs)
                penalised = torch.where(free, 0.0, penalised)
            loss = loss + c.residual_penalty * penalised.sum(-1).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.actor_optimizer.step()
        self.num_actor_updates += 1
        return loss.detach()

    def _penalty_free(self, raw_obs: Tensor) -> Tensor:
        """(B, A) the entries the residual penalty leaves free: ``unpenalized_dims``, and of those
        only where they act on the applied action (``acting_of``, e.g. the gripper only where the
        phase lets the policy release). Where an entry acts on nothing the critic cannot value it,
        and unpenalised it drifts (to a saturated release command a later phase then obeys at
        once: a place released in mid-air)."""
        free = torch.zeros(raw_obs.shape[0], self.act_dim, dtype=torch.bool, device=self.device)
        free[:, self._free_dims] = True
        if self.acting_of is not None:
            free &= self.acting_of(raw_obs).to(self.device)
        return free

    # Checkpoints ----------------------------------------------------------------------------------

    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        state = self._common_state(self.config) | {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "counters": {
                "num_transitions": self.num_transitions,
                "num_critic_updates": self.num_critic_updates,
                "num_actor_updates": self.num_actor_updates,
                "update_credit": self._update_credit,
                "last_actor_loss": self._last_actor_loss,
            },
        }
        if include_buffer:
            state["buffer"] = self.buffer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore everything; the replay buffer only if the checkpoint has one (else kept as is)."""
        self._load_common_state(state)
        for name in ("actor", "critic", "actor_target", "critic_target"):
            getattr(self, name).load_state_dict(state[name])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        counters = state["counters"]
        self.num_transitions = int(counters["num_transitions"])
        self.num_critic_updates = int(counters["num_critic_updates"])
        self.num_actor_updates = int(counters["num_actor_updates"])
        self._update_credit = float(counters["update_credit"])
        self._last_actor_loss = float(counters["last_actor_loss"])
        if "buffer" in state:
            self.buffer.load_state_dict(state["buffer"])
