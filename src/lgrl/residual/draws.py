"""Balanced draws of alternatives for the episodes that choose without a critic.

The LLM-only policy and an evaluation whose critic is not trusted yet take each primitive's
alternative "uniformly". Independent draws over 20 episodes of a 2 x 2 plan give the one working
combination anywhere from 2 to 9 times, so the LLM-only line measured the draws as much as the
policy. Here each episode is dealt a whole combination (one alternative per primitive) from a
shuffled deck of all combinations, re-shuffled when it runs out: over k full decks every
combination is played exactly k times, and which episode plays which is still random.
"""

from __future__ import annotations

import math

import torch

from lgrl.rl.seeding import make_generator


class BalancedDraws:
    """Deals (P,) combinations of alternatives from shuffled decks of all ``prod(m_j)`` of them."""

    def __init__(self, num_alternatives: list[int], seed: int):
        if not num_alternatives or min(num_alternatives) < 1:
            raise ValueError(f"every primitive needs an alternative, got {num_alternatives}")
        self.num_alternatives = list(num_alternatives)
        self.combinations = math.prod(self.num_alternatives)
        self._seed = seed
        self.restart()

    def restart(self) -> None:
        """Deal the same sequence again (two evaluations from one seed see the same draws)."""
        self._generator = make_generator(self._seed, "cpu")
        self._deck = torch.empty(0, dtype=torch.long)

    def take(self, n: int) -> torch.Tensor:
        """(n, P) long: the next ``n`` combinations, one per episode starting now."""
        while len(self._deck) < n:
            shuffled = torch.randperm(self.combinations, generator=self._generator)
            self._deck = torch.cat([self._deck, shuffled])
        flat, self._deck = self._deck[:n], self._deck[n:]
        return self._unravel(flat)

    def _unravel(self, flat: torch.Tensor) -> torch.Tensor:
        """Mixed-radix digits of ``flat``: primitive j's alternative is digit j (radix m_j)."""
        columns = []
        for m in self.num_alternatives:
            columns.append(flat % m)
            flat = flat // m
        return torch.stack(columns, dim=-1)
