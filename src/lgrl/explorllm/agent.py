"""SAC over ExploRLLM's hybrid action: a discrete (primitive, object) and a continuous residual.

The discrete part is a categorical over every (primitive, slot); each of those has its own
tanh-squashed Gaussian over the residual xy. Because the number of discrete choices is small
(2 x M), expectations over it are computed exactly instead of sampled (the hybrid SAC of
Delalleau et al., 2019): the critic target is

    V(s') = sum_a pi(a|s') [min_j Q'_j(s', a, x'_a) - alpha_c log pi(x'_a|s', a)] + alpha_d H(pi(.|s'))

and the actor minimises the same expectation at s with x_a reparameterised. Two temperatures are
tuned, one per entropy. The critic trains the shared trunk; the actor reads its tokens detached
(as image-based SAC agents do), with its own head.

Why written here: Stable-Baselines3 and CleanRL have no SAC for parameterised (hybrid) action
spaces, and this one needs the object-slot structure of the network anyway.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor

from lgrl.explorllm.layout import ObjectLayout
from lgrl.explorllm.network import ObjectCritic, PolicyHead
from lgrl.rl.buffers import ReplayBuffer
from lgrl.rl.seeding import generator_state, make_generator, seeded_torch, set_generator_state


@dataclass
class HybridSACConfig:
    """Hyper-parameters of :class:`HybridSACAgent`."""

    gamma: float = 0.95
    """discount; ExploRLLM's episodes are a few primitive steps long"""
    tau: float = 0.005
    """Polyak coefficient of the target critic"""
    lr: float = 3e-4
    """Adam learning rate of actor, critic and temperatures"""
    batch_size: int = 64
    """transitions per gradient step"""
    buffer_size: int = 100_000
    """replay capacity in transitions"""
    learning_starts: int = 1_000
    """transitions stored before the first update"""
    width: int = 64
    """token width of the trunk"""
    init_alpha: float = 0.1
    """both temperatures at the start"""
    discrete_entropy_fraction: float = 0.3
    """target entropy of the discrete choice, as a fraction of the maximum log(#valid choices)"""
    continuous_target_entropy: float = -2.0
    """target entropy of the residual's Gaussian (-dim, as in SAC)"""


class HybridSACAgent:
    """Acts, stores transitions and learns; see the module docstring."""

    def __init__(self, layout: ObjectLayout, config: HybridSACConfig, seed: int = 0):
        self.layout = layout
        self.config = config
        with seeded_torch(seed):
            self.critic = ObjectCritic(layout, config.width)
            self.actor = PolicyHead(config.width)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha_d = torch.tensor(math.log(config.init_alpha), requires_grad=True)
        self.log_alpha_c = torch.tensor(math.log(config.init_alpha), requires_grad=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.lr)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr)
        self.alpha_opt = torch.optim.Adam([self.log_alpha_d, self.log_alpha_c], lr=config.lr)
        self.buffer = ReplayBuffer(config.buffer_size, layout.obs_dim, 3, seed=seed + 1)
        self.generator = make_generator(seed + 2)
        self.updates = 0

    # ------------------------------------------------------------------ acting
    def _policy(self, tokens: Tensor, valid: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Discrete log-probs (B, K*M), residuals (B, K, M, 2) in [-1, 1], their log-probs
        (B, K, M), and the pre-tanh means (B, K, M, 2)."""
        logits, mean, log_std = self.actor(tokens, valid)
        log_pd = torch.log_softmax(logits.flatten(1), dim=-1)
        noise = torch.randn(mean.shape, generator=self.generator, device=mean.device)
        u = mean + log_std.exp() * noise
        x = torch.tanh(u)
        log_pc = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(
            -1
        ) - torch.log1p(-x.pow(2) + 1e-6).sum(-1)
        return log_pd, x, log_pc, mean

    @torch.no_grad()
    def act(self, obs: Tensor, deterministic: bool = False) -> tuple[Tensor, Tensor]:
        """(B, obs_dim) -> discrete index (B,) and residual (B, 2) in [-1, 1]."""
        tokens, valid = self.critic.trunk(obs)
        log_pd, x, _, mean = self._policy(tokens, valid)
        if deterministic:
            discrete = log_pd.argmax(dim=-1)
            residual = torch.tanh(mean).flatten(1, 2)
        else:
            discrete = torch.multinomial(log_pd.exp(), 1, generator=self.generator).squeeze(-1)
            residual = x.flatten(1, 2)
        rows = torch.arange(len(discrete))
        return discrete, residual[rows, discrete]

    def observe(
        self, obs: Tensor, discrete: Tensor, residual: Tensor, reward: Tensor,
        next_obs: Tensor, terminated: Tensor,
    ) -> None:  # fmt: skip
        action = torch.cat([discrete.float().unsqueeze(-1), residual], dim=-1)
        self.buffer.add(obs, action, reward, next_obs, terminated)

    def ready_to_update(self) -> bool:
        return len(self.buffer) >= max(self.config.learning_starts, self.config.batch_size)

    # ---------------------------------------------------------------- learning
    def _alphas(self) -> tuple[Tensor, Tensor]:
        return self.log_alpha_d.exp().detach(), self.log_alpha_c.exp().detach()

    def update(self) -> dict[str, float]:
        cfg = self.config
        batch = self.buffer.sample(cfg.batch_size)
        alpha_d, alpha_c = self._alphas()
        b = batch.obs.shape[0]
        discrete = batch.action[:, 0].long()
        taken = batch.action[:, 1:]
        # Critic: exact expectation over the next discrete choice.
        with torch.no_grad():
            next_tokens, next_valid = self.critic_target.trunk(batch.next_obs)
            log_pd, x, log_pc, _ = self._policy(next_tokens, next_valid)
            q_next = torch.stack([h(next_tokens, x) for h in self.critic_target.heads]).amin(0)
            pd = log_pd.exp()
            soft = (q_next - alpha_c * log_pc).flatten(1)
            entropy = -(pd * log_pd.nan_to_num(0.0, 0.0, 0.0)).sum(-1)
            v_next = (pd * soft.nan_to_num(0.0, 0.0, 0.0)).sum(-1) + alpha_d * entropy
            target = batch.reward + cfg.gamma * (1.0 - batch.terminated) * v_next
        residual = taken.reshape(b, 1, 1, 2).expand(b, 2, self.layout.max_objects, 2)
        q_all, tokens, valid = self.critic(batch.obs, residual)
        q_taken = q_all.flatten(2)[:, torch.arange(b), discrete]
        critic_loss = torch.stack([F.mse_loss(q, target) for q in q_taken]).sum()
        self.critic_opt.zero_grad()
        critic_loss.backward()
        self.critic_opt.step()
        # Actor: same expectation at s, residuals reparameterised, trunk detached.
        tokens = tokens.detach()
        log_pd, x, log_pc, _ = self._policy(tokens, valid)
        q_pi = torch.stack([h(tokens, x) for h in self.critic.heads]).amin(0).flatten(1)
        pd = log_pd.exp()
        safe_log_pd = log_pd.nan_to_num(0.0, 0.0, 0.0)
        inner = alpha_d * safe_log_pd + alpha_c * log_pc.flatten(1) - q_pi
        actor_loss = (pd * inner.nan_to_num(0.0, 0.0, 0.0)).sum(-1).mean()
        self.actor_opt.zero_grad()
        actor_loss.backward()
        self.actor_opt.step()
        # Temperatures: each entropy towards its target.
        entropy_d = -(pd * safe_log_pd).sum(-1).detach()
        expected_log_pc = (pd * log_pc.flatten(1).nan_to_num(0.0, 0.0, 0.0)).sum(-1).detach()
        target_d = cfg.discrete_entropy_fraction * valid.sum(-1).mul(2).float().log()
        alpha_loss = (self.log_alpha_d * (entropy_d - target_d)).mean() - (
            self.log_alpha_c * (expected_log_pc + cfg.continuous_target_entropy)
        ).mean()
        self.alpha_opt.zero_grad()
        alpha_loss.backward()
        self.alpha_opt.step()
        with torch.no_grad():
            for p, tp in zip(
                self.critic.parameters(), self.critic_target.parameters(), strict=True
            ):
                tp.lerp_(p, cfg.tau)
        self.updates += 1
        return {
            "loss/critic": float(critic_loss.detach()),
            "loss/actor": float(actor_loss.detach()),
            "alpha/discrete": float(alpha_d),
            "alpha/continuous": float(alpha_c),
            "entropy/discrete": float(entropy_d.mean()),
            "q/mean": float(q_taken.detach().mean()),
        }

    # ------------------------------------------------------------- checkpoints
    def state_dict(self, include_buffer: bool = False) -> dict[str, Any]:
        state: dict[str, Any] = {
            "config": asdict(self.config),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor": self.actor.state_dict(),
            "log_alpha": torch.stack([self.log_alpha_d, self.log_alpha_c]).detach(),
            "critic_opt": self.critic_opt.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict(),
            "generator": generator_state(self.generator),
            "updates": self.updates,
        }
        if include_buffer:
            state["buffer"] = self.buffer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor.load_state_dict(state["actor"])
        with torch.no_grad():
            self.log_alpha_d.copy_(state["log_alpha"][0])
            self.log_alpha_c.copy_(state["log_alpha"][1])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.alpha_opt.load_state_dict(state["alpha_opt"])
        set_generator_state(self.generator, state["generator"])
        self.updates = int(state["updates"])
        if "buffer" in state:
            self.buffer.load_state_dict(state["buffer"])
