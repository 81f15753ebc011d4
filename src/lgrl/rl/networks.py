"""Networks shared by the agents: one MLP builder, the actor/critic heads, an observation normaliser.

The residual agents' policy heads are zero-initialised (weights and bias): at initialisation the
residual is exactly 0, so training starts from the LLM base policy instead of wrecking it.
Gradients still reach the zero layer (they depend on the hidden activations), so it learns.
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, TypeVar

import torch
import torch.nn.functional as F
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
    """TD3 actor: a_re = tanh(MLP(obs)); with ``zero_init_output`` (the residual's default) the
    output layer is zero-initialised, so a_re = 0 at init."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden_sizes: Sequence[int],
        activation: str,
        zero_init_output: bool = True,
    ):
        super().__init__()
        self.net = mlp(obs_dim, act_dim, hidden_sizes, activation, zero_init_output)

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


@contextlib.contextmanager
def no_parameter_grads(module: nn.Module) -> Iterator[None]:
    """Run ``module`` in an autograd graph that reaches its inputs but not its parameters.

    An actor's loss needs dQ/da only; the critic's parameter gradients it would also compute are
    cleared before the critic's own update. Skipping them leaves every result the same and saves
    about a fifth of an actor update with RLPD's 10 critics (measured on the 2-core CPU machine).
    """
    params = [p for p in module.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
"""Range of the squashed-Gaussian actor's log-std: below -5 the log-probs (and the entropy term)
blow up, above 2 the tanh squashing turns the policy into a bang-bang one."""


class SquashedGaussianActor(nn.Module):
    """SAC policy: a = tanh(u), u ~ N(mean(obs), std(obs)), mean and log-std heads on one trunk.

    The log-std head's output is mapped smoothly into [LOG_STD_MIN, LOG_STD_MAX] (a hard clamp
    would stop its gradient at the bounds); a raw output of 0 is std = exp(-1.5) = 0.22, close to
    TD3's exploration noise, which is what the residual use wants at init. ``zero_init_mean``
    zero-initialises the mean head, so the deterministic residual tanh(mean) is exactly 0 at init.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden_sizes: Sequence[int],
        activation: str,
        zero_init_mean: bool = True,
    ):
        super().__init__()
        if not hidden_sizes:
            raise ValueError("SquashedGaussianActor needs at least one hidden layer")
        *inner, width = hidden_sizes
        self.trunk = nn.Sequential(
            mlp(obs_dim, width, inner, activation), ACTIVATIONS[activation]()
        )
        self.mean = nn.Linear(width, act_dim)
        self.log_std = nn.Linear(width, act_dim)
        if zero_init_mean:
            nn.init.zeros_(self.mean.weight)
            nn.init.zeros_(self.mean.bias)

    def forward(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """(mean, log_std) of the pre-squash Gaussian."""
        hidden = self.trunk(obs)
        raw: Tensor = self.log_std(hidden)
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(raw) + 1.0)
        mean: Tensor = self.mean(hidden)
        return mean, log_std

    if TYPE_CHECKING:

        def __call__(self, obs: Tensor) -> tuple[Tensor, Tensor]: ...

    def deterministic(self, obs: Tensor) -> Tensor:
        """tanh(mean): the policy's mode-like action for evaluation and the selector's value."""
        mean, _ = self(obs)
        return torch.tanh(mean)

    def sample(self, obs: Tensor, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        """A reparameterised sample a = tanh(mean + std * eps) and its log-density log pi(a|s).

        The noise comes from ``generator`` (the agent's own stream), not torch's global RNG. The
        tanh change of variables uses log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), which
        stays finite where tanh(u) rounds to +-1.
        """
        mean, log_std = self(obs)
        eps = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
        u = mean + log_std.exp() * eps
        gaussian = -0.5 * eps.square() - log_std - 0.5 * math.log(2.0 * math.pi)
        squash = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
        return torch.tanh(u), (gaussian - squash).sum(-1)


class QEnsemble(nn.Module):
    """``num_members`` independent Q(s, a) MLPs with stacked weights, one batched matmul per layer.

    Stacked (E, in, out) weights rather than a ModuleList of MLPs: RLPD runs 10 critics at a high
    update-to-data ratio, and one batched matmul per layer launches one kernel for all members
    instead of E small ones, which is what a GPU run pays for (not measured here: no GPU); a
    subset of members is plain indexing of the (E, B) output. On one CPU thread (batch 256,
    256x256) it is as fast as the loop for E = 2 and ~20% slower for E = 10 (CPU bmm is slower
    than mm). Each member is initialised like ``nn.Linear``
    (U(-1/sqrt(fan_in), 1/sqrt(fan_in)) weights and biases), independently of the others.
    ``layer_norm`` puts a LayerNorm (per-member affine) after every hidden linear layer, before
    the activation, as RLPD does to keep an ensemble's extrapolated values bounded.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden_sizes: Sequence[int],
        activation: str,
        num_members: int,
        layer_norm: bool = False,
    ):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(
                f"unknown activation {activation!r}; choose from {sorted(ACTIVATIONS)}"
            )
        if num_members < 1:
            raise ValueError(f"num_members must be >= 1, got {num_members}")
        self.num_members = num_members
        self.layer_norm = layer_norm
        self.activation = ACTIVATIONS[activation]()
        widths = [obs_dim + act_dim, *hidden_sizes, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        self.norm_scales = nn.ParameterList()
        self.norm_shifts = nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(widths):
            bound = 1.0 / math.sqrt(fan_in)
            weight = torch.empty(num_members, fan_in, fan_out).uniform_(-bound, bound)
            bias = torch.empty(num_members, 1, fan_out).uniform_(-bound, bound)
            self.weights.append(nn.Parameter(weight))
            self.biases.append(nn.Parameter(bias))
        if layer_norm:
            for width in hidden_sizes:
                self.norm_scales.append(nn.Parameter(torch.ones(num_members, 1, width)))
                self.norm_shifts.append(nn.Parameter(torch.zeros(num_members, 1, width)))

    def forward(self, obs: Tensor, action: Tensor, members: Tensor | None = None) -> Tensor:
        """(B, obs_dim), (B, act_dim) -> (E, B): every member's Q of the same batch, or only those
        of ``members`` (K,) indices -> (K, B). The subset runs only its own members' weights:
        RLPD's target takes 2 of 10 critics, and computing all 10 to keep 2 cost an eighth of its
        learner's time per env step on one CPU thread (``benchmarks/rlpd_update_time.py``)."""
        x = torch.cat([obs, action], dim=-1)  # (B, in); matmul broadcasts it over the members

        def pick(stacked: Tensor) -> Tensor:
            return stacked if members is None else stacked[members]

        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.matmul(x, pick(weight)) + pick(bias)
            if i < last:
                if self.layer_norm:
                    scale, shift = pick(self.norm_scales[i]), pick(self.norm_shifts[i])
                    x = F.layer_norm(x, x.shape[-1:]) * scale + shift
                x = self.activation(x)
        return x.squeeze(-1)

    if TYPE_CHECKING:

        def __call__(
            self, obs: Tensor, action: Tensor, members: Tensor | None = None
        ) -> Tensor: ...
