"""Affordance selection: which of the LLM's alternative goals a primitive pursues (LGRL eq. 6-8).

When primitive j starts in a batch of envs, the caller scores each of its m_j alternatives with the
critic (PPO: V(s, g); TD3: Q1(s, g, pi(s, g))) and asks this selector to choose. In training,

    p(g_j^i) ∝ exp(beta * clip(V_i - mean_valid(V), -value_clip, value_clip)) * c_j^i,

an alternative is sampled from p and its uncertainty score decays, c <- max(c - alpha * c, c_min)
(eq. 8), once per selection. For the first ``warmup_episodes`` episodes the critic is untrained, so
p ∝ c only. In evaluation the highest-valued alternative is taken and nothing changes.

Two training rules (``SelectorConfig.rule``):

- ``paper``: eq. 6-8 as above. The critic's values of alternatives that never succeed can stay
  close to the others' (a critic trained on shaped intrinsic rewards values a grasp that fails
  later almost like one that works), so such an alternative keeps about its share of episodes.
- ``outcomes`` (default): eq. 6-8 multiplied by each alternative's probability of being the one
  that succeeds most often, given the training episodes that took it, p ∝ exp(β·V)·c·w_i with
  w_i = P(θ_i = max_k θ_k), θ_k ~ Beta(1 + successes_k, 1 + failures_k). Sampling from w is
  Thompson sampling (Thompson, 1933; Chapelle & Li, 2011, "An Empirical Evaluation of Thompson
  Sampling"); the counts are those of a sliding window of about ``outcome_window`` recent episodes
  (sliding-window Thompson sampling, Trovò et al., 2020), because an alternative's success rises
  as the residual learns. w is computed exactly (numerical integration over θ), not sampled, and
  kept above ``outcome_floor`` so that no alternative is dropped for good. Before any episode
  succeeds all w are equal up to their counts, and p is eq. 6-8's; an alternative with many
  failures while another succeeds gets w ≈ 0.

Centring per row makes p invariant to the critic's overall scale drift; clipping bounds how sharply
an early, over-confident critic can rule an alternative out *(ref)*.

Alternatives may be marked unavailable per env (``valid`` mask, or a non-finite value, e.g. a goal
a primitive could not build): they get p = 0 and take no part in the centring. A row with no valid
alternative falls back to choosing by c alone among all of them.

All work is batched over envs; a primitive with a single alternative costs nothing (always 0).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal

import torch
from torch import Tensor

from lgrl.rl.seeding import derive_seed, generator_state, make_generator, set_generator_state


@dataclass
class SelectorConfig:
    """Hyper-parameters of :class:`AffordanceSelector`, defaults *(ref)*."""

    beta: float = 1.25
    """temperature of eq. 6/7: how sharply higher-valued alternatives are preferred"""
    alpha: float = 0.0002
    """decay rate of an alternative's uncertainty score per selection (eq. 8)"""
    c_min: float = 0.2
    """lower bound of the uncertainty score, so no alternative is ever abandoned entirely"""
    c_init: float = 1.0
    """initial uncertainty score of every alternative"""
    warmup_episodes: int = 100
    """finished episodes during which choices follow c only (the critic is still meaningless)"""
    value_clip: float = 0.8
    """centred values are clipped to [-value_clip, value_clip] before exp(beta * .): the odds of
    any two alternatives stay within exp(2 * beta * value_clip) ≈ 7.4 (p ≤ 0.88 of two), so one the
    critic only slightly disfavours, e.g. a grasp that works but takes longer, is still tried"""
    eval_min_episodes: int = 20
    """evaluation trusts the critic on a primitive only once each of its alternatives has ended
    this many training episodes; until then it draws uniformly, as the LLM-only policy does"""
    eval_margin: float = 0.1
    """evaluation takes the critic's argmax among the alternatives whose recent training success
    is within this of the best alternative's"""
    outcome_window: int = 100
    """recent training success per alternative averages over about this many episodes"""
    eval_confidence: float = 0.95
    """under the ``outcomes`` rule, evaluation also trusts the critic once the alternative most
    likely to be the best has ``eval_min_episodes`` outcomes and at least this probability of
    being the best (see :meth:`AffordanceSelector.trusted`)"""
    rule: Literal["outcomes", "paper"] = "outcomes"
    """training choice: ``outcomes`` weighs eq. 6-8 by each alternative's probability of being
    the most successful one given its training episodes (see the module docstring); ``paper``
    is eq. 6-8 alone"""
    outcome_floor: float = 0.01
    """least outcome weight w of an alternative (``rule="outcomes"``): one that failed every
    time while another succeeds is still tried in about this share of the selections, more
    where the critic or its uncertainty score favour it"""

    def __post_init__(self) -> None:
        if self.beta < 0 or not 0.0 <= self.alpha < 1.0:
            raise ValueError("need beta >= 0 and 0 <= alpha < 1")
        if not 0.0 < self.c_min <= self.c_init:
            raise ValueError("need 0 < c_min <= c_init")
        if self.warmup_episodes < 0 or self.value_clip <= 0:
            raise ValueError("need warmup_episodes >= 0 and value_clip > 0")
        if self.eval_min_episodes < 0 or self.eval_margin < 0 or self.outcome_window < 1:
            raise ValueError("need eval_min_episodes >= 0, eval_margin >= 0, outcome_window >= 1")
        if self.rule not in ("outcomes", "paper"):
            raise ValueError(f"rule must be 'outcomes' or 'paper', got {self.rule!r}")
        if not 0.0 < self.outcome_floor <= 1.0 or not 0.0 < self.eval_confidence <= 1.0:
            raise ValueError("need 0 < outcome_floor <= 1 and 0 < eval_confidence <= 1")


#: Grid points of the numerical integration over a success rate θ in (0, 1).
_THETA_GRID = 1024


def probability_best(successes: Tensor, failures: Tensor) -> Tensor:
    """P(θ_i is the largest) for independent θ_i ~ Beta(1 + successes_i, 1 + failures_i), (m,).

    P(i best) = ∫ f_i(θ) Π_{k≠i} F_k(θ) dθ, by the midpoint rule on a fixed grid; the density
    is normalised on the grid, so the result sums to 1 up to round-off (renormalised). Counts
    may be fractional (a sliding window's effective counts)."""
    theta = (torch.arange(_THETA_GRID, dtype=torch.float64) + 0.5) / _THETA_GRID
    a = 1.0 + successes.to(torch.float64).clamp_min(0.0).unsqueeze(-1)
    b = 1.0 + failures.to(torch.float64).clamp_min(0.0).unsqueeze(-1)
    log_pdf = (a - 1.0) * theta.log() + (b - 1.0) * (1.0 - theta).log()
    pdf = torch.softmax(log_pdf, dim=-1)  # (m, G): mass per grid cell, each row sums to 1
    cdf = pdf.cumsum(-1) - 0.5 * pdf  # at the cell's midpoint
    log_cdf = cdf.clamp_min(1e-300).log()
    others = log_cdf.sum(0, keepdim=True) - log_cdf  # Π_{k≠i} F_k in log space
    best = (pdf * others.exp()).sum(-1)
    return best / best.sum()


class AffordanceSelector:
    """Uncertainty scores and selection among the alternatives of each primitive j (m_j each)."""

    def __init__(
        self, num_alternatives: list[int], config: SelectorConfig | None = None, seed: int = 0
    ):
        if any(m < 1 for m in num_alternatives):
            raise ValueError(f"every primitive needs >= 1 alternative, got {num_alternatives}")
        self.num_alternatives = list(num_alternatives)
        self.config = config or SelectorConfig()
        self.c = [
            torch.full((m,), self.config.c_init, dtype=torch.float64) for m in num_alternatives
        ]
        self.episodes = 0
        self._generator = make_generator(derive_seed(seed, "selector"), "cpu")
        count = len(num_alternatives)
        self._last_p: list[Tensor | None] = [None] * count
        self._last_v: list[Tensor | None] = [None] * count
        # Sums over the training selections since the last stats() call (for logging only).
        self._sum_p = [torch.zeros(m, dtype=torch.float64) for m in num_alternatives]
        self._sum_v = [torch.zeros(m, dtype=torch.float64) for m in num_alternatives]
        self._n_v = [torch.zeros(m, dtype=torch.float64) for m in num_alternatives]
        self._chosen = [torch.zeros(m, dtype=torch.float64) for m in num_alternatives]
        #: Training episodes ended per alternative, and their recent success (running mean over
        #: about ``outcome_window`` episodes): what evaluation checks the critic's choice against.
        self.outcome_count = [torch.zeros(m, dtype=torch.float64) for m in num_alternatives]
        self.outcome_rate = [torch.zeros(m, dtype=torch.float64) for m in num_alternatives]

    @property
    def warming_up(self) -> bool:
        return self.episodes < self.config.warmup_episodes

    def episodes_finished(self, count: int) -> None:
        """Advance the warm-up counter by ``count`` finished (training) episodes."""
        if count < 0:
            raise ValueError(f"count must be >= 0, got {count}")
        self.episodes += int(count)

    # Scoring ---------------------------------------------------------------------------------------

    def _check(self, primitive: int, values: Tensor) -> int:
        if not 0 <= primitive < len(self.num_alternatives):
            raise IndexError(
                f"primitive {primitive} out of range 0..{len(self.num_alternatives) - 1}"
            )
        m = self.num_alternatives[primitive]
        if values.ndim != 2 or values.shape[1] != m:
            raise ValueError(
                f"values for primitive {primitive} must be (B, {m}), got {tuple(values.shape)}"
            )
        return m

    def _valid(self, values: Tensor, valid: Tensor | None) -> Tensor:
        ok = torch.isfinite(values)
        if valid is not None:
            ok = ok & valid.to(device=values.device, dtype=torch.bool)
        return ok | ~ok.any(dim=-1, keepdim=True)  # no valid alternative: all of them

    def outcome_weights(self, primitive: int) -> Tensor:
        """w (m,) of the ``outcomes`` rule: each alternative's probability of having the highest
        success rate given its recent training episodes, at least ``outcome_floor``; all 1
        under the ``paper`` rule."""
        m = self.num_alternatives[primitive]
        if self.config.rule == "paper" or m == 1:
            return torch.ones(m, dtype=torch.float64)
        tries = self.outcome_count[primitive].clamp(max=float(self.config.outcome_window))
        successes = self.outcome_rate[primitive] * tries
        w = probability_best(successes, tries - successes)
        return w.clamp_min(self.config.outcome_floor)

    def _probabilities(self, primitive: int, values: Tensor, ok: Tensor) -> Tensor:
        """Float64 p (B, m) for the valid mask ``ok``; values already float64."""
        cfg = self.config
        prior = self.c[primitive] * self.outcome_weights(primitive)
        logits = prior.to(values.device).log().expand_as(values)
        if not self.warming_up:
            v = torch.where(ok, values, torch.zeros_like(values)).nan_to_num(0.0, 0.0, 0.0)
            mean = v.sum(-1, keepdim=True) / ok.sum(-1, keepdim=True)
            centred = (v - mean).clamp(-cfg.value_clip, cfg.value_clip)
            logits = logits + cfg.beta * centred
        return torch.softmax(logits.masked_fill(~ok, -torch.inf), dim=-1)

    def probabilities(self, primitive: int, values: Tensor, valid: Tensor | None = None) -> Tensor:
        """p (B, m_j) of eq. 6/7 for critic values (B, m_j), times the outcome weights of the
        ``outcomes`` rule; p ∝ c (times those weights) during warm-up."""
        m = self._check(primitive, values)
        if m == 1:
            return torch.ones_like(values)
        v = values.detach().to(torch.float64)
        return self._probabilities(primitive, v, self._valid(v, valid)).to(values.dtype)

    # Choosing --------------------------------------------------------------------------------------

    def select(
        self,
        primitive: int,
        values: Tensor,
        training: bool = True,
        valid: Tensor | None = None,
    ) -> Tensor:
        """Chosen alternative per env, (B,) long on the values' device.

        Training: sample from :meth:`probabilities`, then decay each chosen alternative's c once per
        env that chose it, c <- max(c * (1 - alpha)^k, c_min) (the same as k sequential eq.-8 steps).
        Evaluation: argmax of the value among valid alternatives (ties: lowest index); no state
        changes. With m_j == 1 the values are not looked at.
        """
        m = self._check(primitive, values)
        batch = values.shape[0]
        if m == 1:
            return torch.zeros(batch, dtype=torch.long, device=values.device)
        v = values.detach().to(torch.float64)
        ok = self._valid(v, valid)
        if not training:
            return v.nan_to_num(0.0, 0.0, 0.0).masked_fill(~ok, -torch.inf).argmax(dim=-1)

        p = self._probabilities(primitive, v, ok)
        u = torch.rand(batch, generator=self._generator, dtype=torch.float64).to(p.device)
        cdf = p.cumsum(-1)
        choice = (cdf <= (u * cdf[:, -1]).unsqueeze(-1)).sum(-1).clamp_(max=m - 1)
        # Float round-off can land on a p = 0 alternative; fall back to the most likely one.
        impossible = p.gather(1, choice.unsqueeze(-1)).squeeze(-1) <= 0
        choice = torch.where(impossible, p.argmax(-1), choice)

        counts = torch.bincount(choice, minlength=m).cpu()
        c = self.c[primitive]
        decayed = (c * (1.0 - self.config.alpha) ** counts.to(torch.float64)).clamp_min(
            self.config.c_min
        )
        self.c[primitive] = torch.where(counts > 0, decayed, c)
        self._last_p[primitive] = p.mean(0)
        masked = torch.where(ok, v, torch.full_like(v, torch.nan))
        self._last_v[primitive] = masked.nanmean(0)
        self._sum_p[primitive] += p.sum(0).cpu()
        self._sum_v[primitive] += masked.nan_to_num(0.0).sum(0).cpu()
        self._n_v[primitive] += ok.sum(0).cpu().to(torch.float64)
        self._chosen[primitive] += counts.to(torch.float64)
        return choice

    # Evaluation ----------------------------------------------------------------------------------

    def record_outcomes(self, chosen: Tensor, success: Tensor) -> None:
        """Training episodes that ended: the alternatives they took (B, P) and success (B,)."""
        window = self.config.outcome_window
        chosen, success = chosen.cpu().long(), success.cpu().to(torch.float64)
        for j, m in enumerate(self.num_alternatives):
            if m == 1:
                continue
            for i, s in zip(chosen[:, j].tolist(), success.tolist(), strict=True):
                self.outcome_count[j][i] += 1.0
                step = 1.0 / min(float(self.outcome_count[j][i]), float(window))
                self.outcome_rate[j][i] += step * (s - self.outcome_rate[j][i])

    def trusted(self, primitive: int) -> bool:
        """Whether the training outcomes of ``primitive``'s alternatives are enough to trust the
        critic in evaluation: each has ``eval_min_episodes`` of them, or, under the ``outcomes``
        rule (which gives an alternative that keeps failing few episodes, so it may never reach
        that count), the most likely best has that many and a probability of being the best of
        at least ``eval_confidence``."""
        cfg = self.config
        counts = self.outcome_count[primitive]
        if bool((counts >= cfg.eval_min_episodes).all()):
            return True
        if cfg.rule != "outcomes":
            return False
        w = self.outcome_weights(primitive)
        best = int(w.argmax())
        return bool(counts[best] >= cfg.eval_min_episodes and w[best] >= cfg.eval_confidence)

    def select_for_evaluation(self, primitive: int, values: Tensor, drawn: Tensor) -> Tensor:
        """The evaluation rule, (B,) long; no state changes.

        Until :meth:`trusted`, each env takes ``drawn``, its episode's uniform draw (as the
        LLM-only policy does; see :class:`lgrl.residual.draws.BalancedDraws`), so an untrained
        critic cannot make evaluation worse than the base policy. Then the critic's argmax among
        the alternatives whose recent training success is within ``eval_margin`` of the best:
        the critic chooses among those that work, never one the training episodes showed to fail.
        """
        m = self._check(primitive, values)
        batch = values.shape[0]
        if m == 1:
            return torch.zeros(batch, dtype=torch.long, device=values.device)
        if not self.trusted(primitive):
            return drawn.to(values.device)
        rate = self.outcome_rate[primitive]
        eligible = (rate >= rate.max() - self.config.eval_margin).to(values.device)
        v = values.detach().to(torch.float64).nan_to_num(0.0, 0.0, 0.0)
        return v.masked_fill(~eligible, -torch.inf).argmax(dim=-1)

    # Logging and checkpoints -----------------------------------------------------------------------

    def stats_since_last_call(self) -> dict[str, float]:
        """Per multi-alternative primitive j and alternative i, over the training selections since
        the previous call: mean p, mean V, and the fraction that chose i ("selector/p{j}_{i}",
        "v", "chosen"); with none in between, the last selection's p and V and no fraction (NaN;
        NaN too before the first). Plus c, the recent training success ("success"), the training
        episodes that ended on it ("tries") and the outcome weight w ("best", 1 under the paper's
        rule). Primitives with one alternative are left out. Each call starts a new interval: a
        single selection's p is too noisy to report on its own."""
        out: dict[str, float] = {"selector/warmup": float(self.warming_up)}
        for j, m in enumerate(self.num_alternatives):
            if m == 1:
                continue
            out[f"selector/trusted{j}"] = float(self.trusted(j))
            picks = float(self._chosen[j].sum())
            nan = torch.full((m,), float("nan"), dtype=torch.float64)
            if picks > 0:
                p = self._sum_p[j] / picks
                v = self._sum_v[j] / self._n_v[j]
                chosen = self._chosen[j] / picks
            else:
                last_p, last_v = self._last_p[j], self._last_v[j]
                p = last_p if last_p is not None else nan
                v = last_v if last_v is not None else nan
                chosen = nan
            best = self.outcome_weights(j)
            for i in range(m):
                out[f"selector/p{j}_{i}"] = float(p[i])
                out[f"selector/v{j}_{i}"] = float(v[i])
                out[f"selector/chosen{j}_{i}"] = float(chosen[i])
                out[f"selector/c{j}_{i}"] = float(self.c[j][i])
                out[f"selector/success{j}_{i}"] = float(self.outcome_rate[j][i])
                out[f"selector/tries{j}_{i}"] = float(self.outcome_count[j][i])
                out[f"selector/best{j}_{i}"] = float(best[i])
            for acc in (self._sum_p[j], self._sum_v[j], self._n_v[j], self._chosen[j]):
                acc.zero_()
        return out

    def state_dict(self) -> dict[str, Any]:
        return {
            "num_alternatives": list(self.num_alternatives),
            "config": asdict(self.config),
            "c": [c.clone() for c in self.c],
            "episodes": self.episodes,
            "generator": generator_state(self._generator),
            "outcome_count": [t.clone() for t in self.outcome_count],
            "outcome_rate": [t.clone() for t in self.outcome_rate],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if list(state["num_alternatives"]) != self.num_alternatives:
            raise ValueError(
                f"checkpoint selector has alternatives {state['num_alternatives']}, this one "
                f"{self.num_alternatives}"
            )
        self.c = [c.detach().to("cpu", torch.float64).clone() for c in state["c"]]
        self.episodes = int(state["episodes"])
        set_generator_state(self._generator, state["generator"])
        # Checkpoints from before outcomes were recorded start with none.
        for name in ("outcome_count", "outcome_rate"):
            if name in state:
                setattr(self, name, [t.detach().to("cpu", torch.float64) for t in state[name]])
