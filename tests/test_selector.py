"""Affordance selector: eq. 6/7 probabilities, warm-up, eq. 8 decay, evaluation argmax, state."""

from __future__ import annotations

import io
import math

import pytest
import torch

from lgrl.selector import AffordanceSelector, SelectorConfig, probability_best


def trained(num_alternatives: list[int], **overrides: float) -> AffordanceSelector:
    """A selector past its warm-up, so the critic's values count."""
    return AffordanceSelector(num_alternatives, SelectorConfig(warmup_episodes=0, **overrides))


def test_probabilities_match_eq6_hand_computed() -> None:
    sel = trained([2, 3])
    # Centred [0.5, -0.5] -> p0 = e^0.625 / (e^0.625 + e^-0.625) = sigmoid(1.25).
    # Centred [1.5, -1.5] is clipped to [0.8, -0.8] -> sigmoid(2.0): the most one of two gets.
    values = torch.tensor([[1.0, 0.0], [3.0, 0.0], [10.0, 9.0]], dtype=torch.float64)
    p = sel.probabilities(0, values)
    expected = torch.tensor(
        [
            [0.7772998611746911, 0.2227001388253089],
            [0.8807970779778823, 0.11920292202211769],
            [0.7772998611746911, 0.2227001388253089],  # shift-invariant: only differences count
        ],
        dtype=torch.float64,
    )
    torch.testing.assert_close(p, expected)
    # Three alternatives: mean 0.5, centred [1.5, -0.5, -1] -> clipped [0.8, -0.5, -0.8].
    p3 = sel.probabilities(1, torch.tensor([[2.0, 0.0, -0.5]], dtype=torch.float64))
    torch.testing.assert_close(
        p3,
        torch.tensor(
            [[0.750611584184323, 0.147804184469409, 0.10158423134626793]], dtype=torch.float64
        ),
    )


def test_uncertainty_score_multiplies_probability() -> None:
    sel = trained([2])
    sel.c[0] = torch.tensor([0.5, 1.0], dtype=torch.float64)
    p = sel.probabilities(0, torch.tensor([[1.0, 0.0]], dtype=torch.float64))
    # p0 = 0.5 e^0.625 / (0.5 e^0.625 + e^-0.625) = 1 / (1 + 2 e^-1.25)
    torch.testing.assert_close(p[0, 0], torch.tensor(0.6357240311769904, dtype=torch.float64))


def test_warmup_chooses_by_c_only_then_values_count() -> None:
    sel = AffordanceSelector([2], SelectorConfig(warmup_episodes=3))
    values = torch.tensor([[5.0, -5.0]], dtype=torch.float64)
    torch.testing.assert_close(
        sel.probabilities(0, values), torch.full((1, 2), 0.5, dtype=torch.float64)
    )
    sel.c[0] = torch.tensor([0.25, 0.75], dtype=torch.float64)
    torch.testing.assert_close(
        sel.probabilities(0, values), torch.tensor([[0.25, 0.75]], dtype=torch.float64)
    )
    sel.episodes_finished(2)
    assert sel.warming_up
    sel.episodes_finished(1)
    assert not sel.warming_up
    # Centred ±5 clipped to ±0.8: p0 = 0.25 e^1 / (0.25 e^1 + 0.75 e^-1) = 1 / (1 + 3 e^-2).
    assert float(sel.probabilities(0, values)[0, 0]) == pytest.approx(1 / (1 + 3 * math.exp(-2)))


def test_invalid_alternatives_get_zero_probability_and_are_left_out_of_centring() -> None:
    sel = trained([3])
    values = torch.tensor([[1.0, float("nan"), 0.0], [1.0, 100.0, 0.0]], dtype=torch.float64)
    valid = torch.tensor([[True, True, True], [True, False, True]])
    p = sel.probabilities(0, values, valid)
    expected_row = torch.tensor([0.7772998611746911, 0.0, 0.2227001388253089], dtype=torch.float64)
    torch.testing.assert_close(p, expected_row.expand(2, 3))
    choice = sel.select(0, values, valid=valid)
    assert (choice != 1).all()


def test_decay_eq8_single_steps_floor_and_vectorised_equals_sequential() -> None:
    config = SelectorConfig(alpha=0.1, c_min=0.5, warmup_episodes=0)
    only_first = torch.tensor([[True, False]])
    sel = AffordanceSelector([2], config)
    for k in range(1, 4):
        sel.select(0, torch.zeros(1, 2), valid=only_first)
        torch.testing.assert_close(sel.c[0][0], torch.tensor(max(0.9**k, 0.5), dtype=torch.float64))
    assert sel.c[0][1] == 1.0  # not chosen: unchanged
    for _ in range(10):
        sel.select(0, torch.zeros(1, 2), valid=only_first)
    assert sel.c[0][0] == 0.5  # floored at c_min

    # k selections of the same alternative in one batch == k sequential selections.
    batched = AffordanceSelector([2], SelectorConfig(alpha=0.01, warmup_episodes=0))
    sequential = AffordanceSelector([2], SelectorConfig(alpha=0.01, warmup_episodes=0))
    batched.select(0, torch.zeros(7, 2), valid=only_first.expand(7, 2))
    for _ in range(7):
        sequential.select(0, torch.zeros(1, 2), valid=only_first)
    torch.testing.assert_close(batched.c[0], sequential.c[0])
    torch.testing.assert_close(batched.c[0][0], torch.tensor(0.99**7, dtype=torch.float64))


def test_sampling_follows_probabilities() -> None:
    sel = trained([2], alpha=0.0)
    values = torch.tensor([[1.0, 0.0]]).expand(20_000, 2)
    share = (sel.select(0, values) == 0).double().mean().item()
    assert share == pytest.approx(0.7773, abs=0.015)


def test_evaluation_takes_argmax_and_changes_nothing() -> None:
    sel = trained([3])
    before = sel.state_dict()
    values = torch.tensor([[0.0, 1.0, 1.0], [2.0, 2.0, 0.0], [0.0, 5.0, 1.0]])
    valid = torch.tensor([[True, True, True], [True, True, True], [True, False, True]])
    choice = sel.select(0, values, training=False, valid=valid)
    assert choice.tolist() == [1, 0, 2]
    after = sel.state_dict()
    torch.testing.assert_close(after["c"], before["c"])
    assert torch.equal(after["generator"], before["generator"])
    assert (
        sel.stats_since_last_call()["selector/p0_0"] != sel.stats_since_last_call()["selector/p0_0"]
    )  # NaN: no training select yet


def test_single_alternative_is_free_and_always_zero() -> None:
    sel = AffordanceSelector([1, 2])
    generator_before = sel.state_dict()["generator"]
    assert sel.select(0, torch.zeros(5, 1)).tolist() == [0] * 5
    assert sel.select(0, torch.zeros(5, 1), training=False).tolist() == [0] * 5
    assert torch.equal(sel.probabilities(0, torch.randn(5, 1)), torch.ones(5, 1))
    assert torch.equal(sel.state_dict()["generator"], generator_before)
    assert sel.c[0].tolist() == [1.0]
    assert not any(key.startswith("selector/p0_") for key in sel.stats_since_last_call())


def test_stats_report_p_v_c_per_alternative() -> None:
    sel = trained([1, 2])
    sel.select(1, torch.tensor([[1.0, 0.0], [3.0, 0.0]]))
    stats = sel.stats_since_last_call()
    assert stats["selector/p1_0"] == pytest.approx((0.7772998611746911 + 0.8807970779778823) / 2)
    assert stats["selector/v1_0"] == pytest.approx(2.0)
    assert stats["selector/v1_1"] == pytest.approx(0.0)
    assert stats["selector/c1_0"] + stats["selector/c1_1"] == pytest.approx(
        1.0 + (1 - 0.0002) ** 2, abs=1e-3
    )
    assert stats["selector/warmup"] == 0.0
    assert stats["selector/chosen1_0"] + stats["selector/chosen1_1"] == pytest.approx(1.0)


def test_stats_average_over_the_selections_since_the_last_call() -> None:
    sel = trained([2])
    sel.select(0, torch.tensor([[1.0, 0.0]] * 3))  # p(0) = 0.777 for each of 3 envs
    sel.select(0, torch.tensor([[0.0, 1.0]]))  # p(0) = 0.223 for 1 env
    stats = sel.stats_since_last_call()
    # c decays by a factor 1 - 2e-4 per pick between the calls: hence abs=1e-3.
    assert stats["selector/p0_0"] == pytest.approx((3 * 0.7773 + 0.2227) / 4, abs=1e-3)
    assert stats["selector/v0_0"] == pytest.approx(0.75)
    again = (
        sel.stats_since_last_call()
    )  # nothing selected since: the last selection's p, no choice fraction
    assert again["selector/p0_0"] == pytest.approx(0.2227, abs=1e-3)
    assert again["selector/chosen0_0"] != again["selector/chosen0_0"]


def test_state_round_trip_continues_identically() -> None:
    sel = AffordanceSelector([2, 3], SelectorConfig(alpha=0.05, warmup_episodes=2), seed=7)
    values = torch.randn(16, 3)
    sel.select(1, values)
    sel.episodes_finished(5)
    buffer = io.BytesIO()
    torch.save(sel.state_dict(), buffer)
    buffer.seek(0)
    restored = AffordanceSelector([2, 3], SelectorConfig(alpha=0.05, warmup_episodes=2), seed=0)
    restored.load_state_dict(torch.load(buffer, weights_only=True))
    assert restored.episodes == 5
    assert torch.equal(sel.select(1, values), restored.select(1, values))
    torch.testing.assert_close(sel.c, restored.c)
    with pytest.raises(ValueError, match="alternatives"):
        AffordanceSelector([2]).load_state_dict(sel.state_dict())


def test_same_seed_same_choices() -> None:
    values = torch.randn(64, 2)
    a = trained([2]).select(0, values)
    b = trained([2]).select(0, values)
    assert torch.equal(a, b)


def test_bad_inputs_are_refused() -> None:
    sel = AffordanceSelector([2])
    with pytest.raises(ValueError, match=r"\(B, 2\)"):
        sel.select(0, torch.zeros(4, 3))
    with pytest.raises(IndexError):
        sel.select(1, torch.zeros(4, 2))
    with pytest.raises(ValueError):
        SelectorConfig(c_min=0.0)


def _outcomes(sel: AffordanceSelector, alternative: int, successes: list[bool]) -> None:
    chosen = torch.full((len(successes), 1), alternative)
    sel.record_outcomes(chosen, torch.tensor(successes))


def test_evaluation_draws_uniformly_until_every_alternative_has_outcomes() -> None:
    """An untrained critic that prefers alternative 1 cannot make evaluation pick it every time."""
    sel = trained([2], eval_min_episodes=5)
    values = torch.tensor([[0.0, 5.0]]).expand(400, 2)
    drawn = torch.arange(400) % 2
    _outcomes(sel, 0, [True] * 5)  # alternative 1 has no outcomes yet
    assert not sel.trusted(0)
    assert torch.equal(sel.select_for_evaluation(0, values, drawn), drawn)
    c_before = sel.c[0].clone()
    _outcomes(sel, 1, [False] * 5)
    assert sel.trusted(0) and torch.equal(sel.c[0], c_before)


def test_trusted_evaluation_takes_the_critics_best_among_alternatives_that_work() -> None:
    sel = trained([3], eval_min_episodes=4, eval_margin=0.1)
    _outcomes(sel, 0, [True, True, True, False])  # 0.75
    _outcomes(sel, 1, [False] * 4)  # 0.0: training showed it fails
    _outcomes(sel, 2, [True, True, False, True])  # 0.75
    # The critic's favourite is the failing alternative 1: excluded; 2 beats 0 among the rest.
    values = torch.tensor([[0.0, 9.0, 1.0], [2.0, 9.0, 1.0]])
    drawn = torch.tensor([1, 1])  # ignored once trusted
    assert sel.select_for_evaluation(0, values, drawn).tolist() == [2, 0]
    assert sel.outcome_rate[0].tolist() == pytest.approx([0.75, 0.0, 0.75])


def test_recent_success_follows_a_window_of_episodes() -> None:
    sel = trained([2], outcome_window=4)
    _outcomes(sel, 0, [False] * 20 + [True] * 20)
    assert sel.outcome_rate[0][0] > 0.99 and sel.outcome_count[0][0] == 40


def test_outcomes_survive_a_checkpoint_and_old_checkpoints_load() -> None:
    sel = trained([2])
    _outcomes(sel, 1, [True, False])
    state = sel.state_dict()
    again = trained([2])
    again.load_state_dict(state)
    assert torch.equal(again.outcome_count[0], sel.outcome_count[0])
    assert torch.equal(again.outcome_rate[0], sel.outcome_rate[0])
    old = {k: v for k, v in state.items() if not k.startswith("outcome")}
    fresh = trained([2])
    fresh.load_state_dict(old)
    assert fresh.outcome_count[0].tolist() == [0.0, 0.0]


# The outcome rule (default): eq. 6-8 weighed by P(alternative is the most successful) ----------


def with_outcomes(
    rule: str, outcomes: dict[int, tuple[int, int]], m: int = 2, **overrides: float
) -> AffordanceSelector:
    """A trained selector of one primitive with m alternatives whose training episodes ended
    as given: alternative -> (successes, failures), recorded in an interleaved order."""
    sel = AffordanceSelector([m], SelectorConfig(warmup_episodes=0, rule=rule, **overrides))  # type: ignore[arg-type]
    for i, (wins, losses) in outcomes.items():
        results = [1.0] * wins + [0.0] * losses
        sel.record_outcomes(torch.full((len(results), 1), i), torch.tensor(results))
    return sel


def test_probability_best_matches_monte_carlo_and_sums_to_one() -> None:
    successes = torch.tensor([3.0, 5.0, 0.0])
    failures = torch.tensor([7.0, 5.0, 2.0])
    exact = probability_best(successes, failures)
    draws = torch.distributions.Beta(1.0 + successes, 1.0 + failures).sample((200_000,))
    sampled = torch.bincount(draws.argmax(-1), minlength=3).double() / len(draws)
    torch.testing.assert_close(exact, sampled, atol=0.01, rtol=0.0)
    assert float(exact.sum()) == pytest.approx(1.0)
    # Equal evidence: equal chances, whatever the counts.
    even = probability_best(torch.tensor([4.0, 4.0]), torch.tensor([6.0, 6.0]))
    torch.testing.assert_close(even, torch.tensor([0.5, 0.5], dtype=torch.float64))


def test_without_outcomes_the_outcome_rule_is_the_papers() -> None:
    values = torch.tensor([[1.0, 0.0], [3.0, 0.0]], dtype=torch.float64)
    ours = with_outcomes("outcomes", {}).probabilities(0, values)
    paper = with_outcomes("paper", {}).probabilities(0, values)
    torch.testing.assert_close(ours, paper)


def test_an_alternative_that_always_fails_while_another_works_is_rarely_chosen() -> None:
    outcomes = {0: (0, 20), 1: (8, 12)}
    values = torch.zeros(1000, 2, dtype=torch.float64)  # a critic that cannot tell them apart
    ours = with_outcomes("outcomes", outcomes)
    share = float((ours.select(0, values) == 0).double().mean())
    assert share < 0.03
    assert ours.stats_since_last_call()["selector/best0_0"] == pytest.approx(0.01)
    # The paper's rule ignores the outcomes: half the episodes go to the failing grasp.
    paper = with_outcomes("paper", outcomes)
    assert 0.45 < float((paper.select(0, values) == 0).double().mean()) < 0.55


def test_an_alternative_whose_success_is_rising_keeps_being_explored() -> None:
    # 4 of its 20 episodes succeeded against the other's 10 of 20: behind, not ruled out.
    sel = with_outcomes("outcomes", {0: (4, 16), 1: (10, 10)})
    p = sel.probabilities(0, torch.zeros(1, 2, dtype=torch.float64))
    assert 0.02 < float(p[0, 0]) < 0.2
    # With no success anywhere, the less-tried alternative is preferred (it is less known).
    untried = with_outcomes("outcomes", {0: (0, 30), 1: (0, 5)})
    p = untried.probabilities(0, torch.zeros(1, 2, dtype=torch.float64))
    assert float(p[0, 1]) > 0.7


def test_outcome_weights_use_the_recent_window() -> None:
    # 100 failures, then 40 successes (the residual learned to make it work), against an
    # alternative that always succeeded: over a window of 20 episodes it is back in the running,
    # where all 140 episodes would rule it out.
    sel = with_outcomes("outcomes", {1: (20, 0)}, outcome_window=20)
    sel.record_outcomes(torch.zeros(100, 1, dtype=torch.long), torch.zeros(100))
    sel.record_outcomes(torch.zeros(40, 1, dtype=torch.long), torch.ones(40))
    assert float(sel.outcome_weights(0)[0]) > 0.05
    whole_history = probability_best(torch.tensor([40.0, 20.0]), torch.tensor([100.0, 0.0]))
    assert float(whole_history[0]) < 1e-6


def test_bad_rule_and_floor_are_refused() -> None:
    with pytest.raises(ValueError, match="rule"):
        SelectorConfig(rule="bandit")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="outcome_floor"):
        SelectorConfig(outcome_floor=0.0)


def test_evaluation_trusts_outcomes_that_single_out_the_best_alternative() -> None:
    # The failing grasp ended only 13 training episodes (the outcome rule starves it), so it
    # never reaches eval_min_episodes; the outcomes still leave no doubt which grasp is best.
    outcomes = {0: (0, 13), 1: (10, 20)}
    assert with_outcomes("outcomes", outcomes).trusted(0)
    assert not with_outcomes("paper", outcomes).trusted(0)
    # Two alternatives both working about as well: not singled out, and too few tries of one.
    assert not with_outcomes("outcomes", {0: (5, 8), 1: (10, 20)}).trusted(0)
    chosen = with_outcomes("outcomes", outcomes).select_for_evaluation(
        0, torch.tensor([[5.0, 0.0]]), torch.tensor([0])
    )
    assert chosen.tolist() == [1]  # the critic prefers the failing one: outcomes overrule it
