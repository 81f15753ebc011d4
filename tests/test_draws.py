"""Balanced uniform draws: every combination of alternatives equally often, still shuffled."""

from __future__ import annotations

from collections import Counter

import pytest
import torch

from lgrl.residual.draws import BalancedDraws


def test_full_decks_play_every_combination_equally_often() -> None:
    draws = BalancedDraws([2, 2], seed=0)
    dealt = torch.cat([draws.take(3), draws.take(1), draws.take(16)])  # 5 decks of 4
    counts = Counter(tuple(row) for row in dealt.tolist())
    assert counts == {(0, 0): 5, (0, 1): 5, (1, 0): 5, (1, 1): 5}


def test_mixed_sizes_and_single_alternatives() -> None:
    draws = BalancedDraws([3, 1, 2], seed=4)
    dealt = draws.take(12)
    assert dealt.shape == (12, 3)
    assert dealt[:, 1].eq(0).all()
    assert Counter(tuple(r) for r in dealt.tolist()) == {
        (i, 0, k): 2 for i in range(3) for k in range(2)
    }


def test_restart_deals_the_same_sequence_and_seeds_differ() -> None:
    draws = BalancedDraws([2, 2], seed=1)
    first = draws.take(10)
    draws.restart()
    assert torch.equal(draws.take(10), first)
    others = [BalancedDraws([2, 2], seed=s).take(10) for s in range(2, 6)]
    assert any(not torch.equal(o, first) for o in others), "the order is random"


def test_a_primitive_without_alternatives_is_refused() -> None:
    with pytest.raises(ValueError, match="alternative"):
        BalancedDraws([2, 0], seed=0)
