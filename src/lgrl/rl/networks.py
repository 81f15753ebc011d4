"""Networks shared by the agents: one MLP builder, the actor/critic heads, an observation normaliser.

The residual agents' policy heads are zero-initialised (weights and bias): at initialisation the
residual is exactly 0, so training starts from the LLM base policy instead of wrecking it (SPEC §2).
Gradients still reach the zero layer (they depend on the hidden activations), so it learns.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, TypeVar

import torch
from torch import Tensor, nn
from torch.distributions import Normal

ACTIVATIONS: dict[str, type[nn.Module]] = {
    "relu": nn.ReLU,
    "tanh": nn.Tanh,
    "elu": nn.ELU,
    "leaky_relu": nn.LeakyReLU,
    "silu": nn.SiLU,
}

_M = TypeVar("_M", bound=nn.Module)


def mlp(
    in_dim: int,
    out_dim: int,
    hidden_sizes: Sequence[int],
    activation: str = "relu",
    zero_init_output: bool = False,
) -> nn.Sequential:
    """Linear-activation stack ending in a plain linear layer (PyTorch default init)."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"unknown activation {activation!r}; choose from {sorted(ACTIVATIONS)}")
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden_sizes:
        layers += [nn.Linear(last, width), ACTIVATIONS[activation]()]
        last = width
    output = nn.Linear(last, out_dim)
    if zero_init_output:
        nn.init.zeros_(output.weight)
        nn.init.zeros_(output.bias)
    layers.append(output)
    return nn.Sequential(*layers)


class DeterministicActor(nn.Module):
    """TD3 actor: a_re = tanh(MLP(obs)); output layer zero-initialised, so a_re = 0 at init."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int], activation: str):
        super().__init__()
        self.net = mlp(obs_dim, act_dim, hidden_sizes, activation, zero_init_output=True)

    def forward(self, obs: Tensor) -> Tensor:
        return torch.tanh(self.net(obs))

    if TYPE_CHECKING:  # nn.Module.__call__ runs forward (plus hooks) but is typed as returning Any

        def __call__(self, obs: Tensor) -> Tensor: ...


class TwinQ(nn.Module):
    """Two independent Q(s, a) MLPs (clipped double-Q); one module so one optimiser covers both."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int], activation: str):
        super().__init__()
        self.q1 = mlp(obs_dim + act_dim, 1, hidden_sizes, activation)
        self.q2 = mlp(obs_dim + act_dim, 1, hidden_sizes, activation)

    def forward(self, obs: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
        x = torch.cat([obs, action], dim=-1)
        q1: Tensor = self.q1(x)
        q2: Tensor = self.q2(x)
        return q1.squeeze(-1), q2.squeeze(-1)

    if TYPE_CHECKING:

        def __call__(self, obs: Tensor, action: Tensor) -> tuple[Tensor, Tensor]: ...

    def q1_value(self, obs: Tensor, action: Tensor) -> Tensor:
        """Q1 only: what the actor loss and the affordance selector use (eq. 7)."""
        q1: Tensor = self.q1(torch.cat([obs, action], dim=-1))
        return q1.squeeze(-1)


class GaussianActor(nn.Module):
    """PPO policy: N(mean(obs), exp(log_std)) with a zero-initialised mean head and a
    state-independent log-std parameter (exploration scale that PPO itself adapts)."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden_sizes: Sequence[int],
        activation: str,
        log_std_init: float,
    ):
        super().__init__()
        self.mean = mlp(obs_dim, act_dim, hidden_sizes, activation, zero_init_output=True)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std_init)))

    def forward(self, obs: Tensor) -> Normal:
        mean: Tensor = self.mean(obs)
        return Normal(mean, self.log_std.exp().expand_as(mean), validate_args=False)

    if TYPE_CHECKING:

        def __call__(self, obs: Tensor) -> Normal: ...


class ValueNet(nn.Module):
    """State value V(s) as its own MLP (no trunk shared with the policy)."""

    def __init__(self, obs_dim: int, hidden_sizes: Sequence[int], activation: str):
        super().__init__()
        self.net = mlp(obs_dim, 1, hidden_sizes, activation)

    def forward(self, obs: Tensor) -> Tensor:
        value: Tensor = self.net(obs)
        return value.squeeze(-1)

    if TYPE_CHECKING:

        def __call__(self, obs: Tensor) -> Tensor: ...


class RunningNorm(nn.Module):
    """Running mean/variance of observations (parallel-merge update); normalises and clips.

    Statistics are buffers, so they travel in ``state_dict`` and move with ``.to(device)``.
    """

    # Declared so the type checker knows the registered buffers are tensors (nn.Module's
    # __getattr__ is typed as returning Tensor | Module).
    mean: Tensor
    var: Tensor
    count: Tensor

    def __init__(self, dim: int, clip: float = 10.0, eps: float = 1e-8):
        super().__init__()
        self.clip = clip
        self.eps = eps
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: Tensor) -> None:
        x = x.to(torch.float64)
        batch_count = x.shape[0]
        batch_mean = x.mean(0)
        batch_var = x.var(0, unbiased=False)
        delta = batch_mean - self.mean
        total = self.count + batch_count
        m2 = (
            self.var * self.count
            + batch_var * batch_count
            + delta.square() * self.count * batch_count / total
        )
        self.mean += delta * batch_count / total
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def forward(self, x: Tensor) -> Tensor:
        std = (self.var + self.eps).sqrt()
        return ((x - self.mean.to(x.dtype)) / std.to(x.dtype)).clamp(-self.clip, self.clip)

    if TYPE_CHECKING:

        def __call__(self, x: Tensor) -> Tensor: ...


@torch.no_grad()
def soft_update_(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak averaging: target <- (1 - tau) * target + tau * source."""
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        t.lerp_(s, tau)


def freeze_(module: _M) -> _M:
    """Mark a (target) network as not trainable."""
    for p in module.parameters():
        p.requires_grad_(False)
    return module
