"""PPO (Schulman et al., 2017) with a Gaussian residual policy, clipped surrogate and GAE.

LGRL specifics: the mean head is zero-initialised, so the mean residual is 0 at init and the agent
starts as the LLM base policy plus Gaussian exploration of std exp(log_std_init) on the residual.
Defaults follow the reference's ManiSkill PPO *(ref)* where it sets them (gamma 0.99, GAE lambda
0.95, ratio clip 0.2, 4 minibatches, grad-norm clip 0.5, lr 3e-4, running observation
normalisation) and CleanRL otherwise; the initial log-std is lower than the reference's (see
``PPOConfig.log_std_init``).

Act/observe protocol: ``act(obs)`` (stochastic) caches what the rollout needs for that batch -- the
normalised obs, the *unclipped* Gaussian sample, its log-prob and V(s) -- and returns the sample
clipped to [-1, 1]. The next ``observe(obs, ...)`` must be for that same obs; it stores the cached
sample (the ``action`` argument is only shape-checked) so the log-probs stay those of the
distribution that was sampled. ``act(..., deterministic=True)`` and ``value`` do not touch the cache,
so evaluation or the affordance selector may run between ``act`` and ``observe``.

Time limits: a truncated, non-terminated step bootstraps from V(final obs) (see
:func:`lgrl.rl.buffers.compute_gae`); a terminated one does not.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import torch
from torch import Tensor, nn

from lgrl.rl.base import Agent
from lgrl.rl.buffers import RolloutBuffer
from lgrl.rl.networks import GaussianActor, ValueNet
from lgrl.rl.seeding import (
    derive_seed,
    seeded_torch,
)


@dataclass
class PPOConfig:
    """Hyper-parameters of :class:`PPOAgent`."""

    num_steps: int = 128
    """rollout length per env; one update every num_steps env steps (batch = num_steps * N)"""
    gamma: float = 0.99
    """discount factor *(ref)*; lgrl's episodes are 30-150 control steps, so 0.99 keeps the
    success bonus visible from the first step"""
    gae_lambda: float = 0.95
    """GAE lambda *(ref)*"""
    learning_rate: float = 3e-4
    """Adam learning rate (policy and value)"""
    update_epochs: int = 10
    """passes over each rollout"""
    value_warmup_updates: int = 5
    """first updates that fit only the value net: advantages from an untrained V are noise, and
    following them moves the residual away from the base policy for nothing"""
    residual_penalty: float = 0.1
    """weight of mean(mu^2) (the policy's mean residual) in the loss, as in TD3: the residual
    stays a correction of the base policy unless the advantages clearly say otherwise"""
    num_minibatches: int = 4
    """minibatches per epoch *(ref)*; minibatch size = num_steps * N / num_minibatches"""
    clip_coef: float = 0.2
    """surrogate ratio clip *(ref)*"""
    clip_vloss: bool = False
    """clip the value loss around the rollout's values (off: it tends not to help)"""
    vf_clip_coef: float = 0.2
    """clip range of the value prediction when clip_vloss is on (in return units)"""
    vf_coef: float = 0.5
    """value loss weight"""
    ent_coef: float = 0.0
    """entropy bonus weight"""
    max_grad_norm: float = 0.5
    """gradient-norm clip, applied to the policy's and the value net's gradients separately so
    large value gradients (success bonuses) do not scale the policy step down"""
    norm_adv: bool = True
    """normalise advantages per minibatch"""
    target_kl: float | None = 0.05
    """stop the epochs early once the approximate KL of an epoch exceeds this (None: never)"""
    log_std_init: float = -1.6
    """initial log-std of the residual's Gaussian: std 0.2 on a_re (0.1 on the action at lambda
    0.5), the same exploration as TD3's noise. The reference's -1 (std 0.37) made 9 in 10 of our
    PickCube training episodes fail, so the data held almost no successes to learn from."""
    hidden_sizes: tuple[int, ...] = (256, 256)
    """hidden layer widths of the policy and of the value net"""
    activation: str = "tanh"
    """hidden activation (a key of ``lgrl.rl.networks.ACTIVATIONS``)"""
    normalize_obs: bool = True
    """normalise observations by running mean/std *(ref)*; statistics are updated in ``observe``,
    after the step is stored, so every stored obs is normalised as it was when acted on"""
    seed: int = 0
    """seed of the agent's own RNG streams: network init, action sampling, minibatch order"""

    def __post_init__(self) -> None:
        if min(self.num_steps, self.update_epochs, self.num_minibatches) < 1:
            raise ValueError("num_steps, update_epochs and num_minibatches must be >= 1")


class _ActCache(NamedTuple):
    obs: Tensor  # raw, to check observe() is for the same batch
    norm_obs: Tensor
    sample: Tensor  # unclipped
    logprob: Tensor
    value: Tensor


class PPOAgent(Agent):
    """PPO on a residual action; see the module docstring for the act/observe protocol."""

    algo = "ppo"

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: PPOConfig | None = None,
        device: torch.device | str = "cpu",
    ):
        self.config = c = config or PPOConfig()
        self._setup(obs_dim, act_dim, device, c.seed, c.normalize_obs)
        with seeded_torch(derive_seed(c.seed, "ppo/init")):
            policy = GaussianActor(obs_dim, act_dim, c.hidden_sizes, c.activation, c.log_std_init)
            value_net = ValueNet(obs_dim, c.hidden_sizes, c.activation)
        self.policy = policy.to(self.device)
        self.value_net = value_net.to(self.device)
        self.optimizer = torch.optim.Adam(
            itertools.chain(self.policy.parameters(), self.value_net.parameters()),
            lr=c.learning_rate,
        )
        self.rollout: RolloutBuffer | None = None  # allocated when N is first seen
        self._cache: _ActCache | None = None
        self.num_transitions = 0
        self.num_updates = 0

    # Acting ---------------------------------------------------------------------------------------

    @torch.no_grad()
    def act(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        """Clipped Gaussian sample (caching it for ``observe``), or the clipped mean."""
        obs = self._obs(obs)
        x = self._normalize(obs)
        if deterministic:
            mean: Tensor = self.policy.mean(x)
            return mean.clamp(-1.0, 1.0)
        dist = self.policy(x)
        noise = torch.randn(dist.loc.shape, generator=self._act_generator, device=self.device)
        sample = dist.loc + dist.scale * noise
        logprob = dist.log_prob(sample).sum(-1)
        self._cache = _ActCache(obs, x, sample, logprob, self.value_net(x))
        return sample.clamp(-1.0, 1.0)

    @torch.no_grad()
    def value(self, obs: Tensor) -> Tensor:
        """V(s) (eq. 6)."""
        return self.value_net(self._normalize(self._obs(obs)))

    # Learning -------------------------------------------------------------------------------------

    def observe(
        self,
        obs: Tensor,
        action: Tensor,
        reward: Tensor,
        next_obs: Tensor,
        terminated: Tensor,
        truncated: Tensor,
    ) -> None:
        """Store the step acted on by the last stochastic ``act``; see the module docstring."""
        obs, action, reward, next_obs, terminated, truncated = self._transition(
            obs, action, reward, next_obs, terminated, truncated
        )
        cache = self._cache
        if cache is None or not torch.equal(cache.obs, obs):
            raise RuntimeError(
                "PPO.observe(obs, ...) must follow act(obs) (stochastic) for the same obs"
            )
        n = obs.shape[0]
        if self.rollout is None or self.rollout.num_envs != n:
            if self.rollout is not None and self.rollout.step > 0:
                raise ValueError(
                    f"the number of envs changed mid-rollout ({self.rollout.num_envs} -> {n})"
                )
            self.rollout = RolloutBuffer(
                self.config.num_steps, n, self.obs_dim, self.act_dim, self.device
            )
        with torch.no_grad():
            next_value = self.value_net(self._normalize(next_obs))
        self.rollout.add(
            obs=cache.norm_obs,
            actions=cache.sample,
            logprobs=cache.logprob,
            rewards=reward,
            values=cache.value,
            next_values=next_value,
            terminated=terminated,
            dones=terminated | truncated,
        )
        if self.obs_norm is not None:
            self.obs_norm.update(obs)
        self._cache = None
        self.num_transitions += n

    def holds_experience(self) -> bool:
        """A rollout is cleared by each update, so right after one nothing would be lost."""
        return self.rollout is not None and self.rollout.step > 0

    def ready_to_update(self) -> bool:
        """True once ``num_steps`` steps per env are stored."""
        return self.rollout is not None and self.rollout.full

    def advantages(self) -> tuple[Tensor, Tensor]:
        """GAE advantages and returns, (T, N) each, of the steps stored so far."""
        if self.rollout is None:
            raise RuntimeError("no rollout collected yet")
        return self.rollout.advantages(self.config.gamma, self.config.gae_lambda)

    def update(self) -> dict[str, float]:
        """``update_epochs`` passes of minibatch PPO over the full rollout, then clears it."""
        if not self.ready_to_update():
            raise RuntimeError("PPO.update() needs a full rollout; check ready_to_update() first")
        assert self.rollout is not None
        c, r = self.config, self.rollout
        advantages, returns = self.advantages()
        flat = {
            "obs": r.obs.reshape(-1, self.obs_dim),
            "actions": r.actions.reshape(-1, self.act_dim),
            "logprobs": r.logprobs.reshape(-1),
            "values": r.values.reshape(-1),
            "advantages": advantages.reshape(-1),
            "returns": returns.reshape(-1),
        }
        size = flat["logprobs"].shape[0]
        sums: dict[str, Tensor] = {}
        count = 0
        epochs = 0
        for _ in range(c.update_epochs):
            epochs += 1
            order = torch.randperm(size, generator=self._update_generator, device=self.device)
            epoch_kl = []
            for idx in torch.tensor_split(order, min(c.num_minibatches, size)):
                stats = self._minibatch_step({k: v[idx] for k, v in flat.items()})
                for k, v in stats.items():
                    sums[k] = sums.get(k, 0.0) + v
                count += 1
                epoch_kl.append(stats["approx_kl"])
            if c.target_kl is not None and torch.stack(epoch_kl).mean().item() > c.target_kl:
                break
        r.clear()
        self.num_updates += 1
        residual = flat["returns"] - flat["values"]
        var_returns = flat["returns"].var(unbiased=False)
        explained = 1.0 - residual.var(unbiased=False) / var_returns
        metrics = {f"losses/{k}": (v / count).item() for k, v in sums.items()}
        metrics.update(
            {
                "losses/explained_variance": explained.item() if var_returns > 0 else math.nan,
                "train/std": self.policy.log_std.exp().mean().item(),
                "train/epochs": float(epochs),
                "train/grad_steps": float(count),
                "train/updates": float(self.num_updates),
            }
        )
        return metrics

    def _minibatch_step(self, mb: dict[str, Tensor]) -> dict[str, Tensor]:
        c = self.config
        dist = self.policy(mb["obs"])
        logprob = dist.log_prob(mb["actions"]).sum(-1)
        entropy = dist.entropy().sum(-1).mean()
        log_ratio = logprob - mb["logprobs"]
        ratio = log_ratio.exp()
        adv = mb["advantages"]
        if c.norm_adv and adv.numel() > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        policy_loss = torch.maximum(
            -adv * ratio, -adv * ratio.clamp(1.0 - c.clip_coef, 1.0 + c.clip_coef)
        ).mean()
        value = self.value_net(mb["obs"])
        value_loss = (value - mb["returns"]).square()
        if c.clip_vloss:
            clipped = mb["values"] + (value - mb["values"]).clamp(-c.vf_clip_coef, c.vf_clip_coef)
            value_loss = torch.maximum(value_loss, (clipped - mb["returns"]).square())
        value_loss = 0.5 * value_loss.mean()
        penalty = dist.mean.pow(2).sum(-1).mean()
        if self.num_updates < c.value_warmup_updates:
            loss = c.vf_coef * value_loss
        else:
            loss = policy_loss + c.residual_penalty * penalty
            loss = loss - c.ent_coef * entropy + c.vf_coef * value_loss
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.policy.parameters(), c.max_grad_norm)
        nn.utils.clip_grad_norm_(self.value_net.parameters(), c.max_grad_norm)
        self.optimizer.step()
        with torch.no_grad():
            approx_kl = ((ratio - 1.0) - log_ratio).mean()
            clip_fraction = ((ratio - 1.0).abs() > c.clip_coef).float().mean()
        return {
            "policy_loss": policy_loss.detach(),
            "value_loss": value_loss.detach(),
            "entropy": entropy.detach(),
            "approx_kl": approx_kl,
            "clip_fraction": clip_fraction,
        }

    # Checkpoints ----------------------------------------------------------------------------------

    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        """``include_buffer`` adds the rollout collected so far (empty right after an update)."""
        state = self._common_state(self.config) | {
            "policy": self.policy.state_dict(),
            "value_net": self.value_net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "counters": {"num_transitions": self.num_transitions, "num_updates": self.num_updates},
        }
        if include_buffer and self.rollout is not None:
            state["rollout"] = self.rollout.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore everything; a checkpoint without a rollout starts a fresh one."""
        self._load_common_state(state)
        self.policy.load_state_dict(state["policy"])
        self.value_net.load_state_dict(state["value_net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.num_transitions = int(state["counters"]["num_transitions"])
        self.num_updates = int(state["counters"]["num_updates"])
        self._cache = None
        self.rollout = None
        if "rollout" in state:
            rollout = state["rollout"]
            self.rollout = RolloutBuffer(
                self.config.num_steps,
                int(rollout["num_envs"]),
                self.obs_dim,
                self.act_dim,
                self.device,
            )
            self.rollout.load_state_dict(rollout)
