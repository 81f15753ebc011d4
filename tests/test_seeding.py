"""Seeding: global RNG capture/restore, derived streams, checkpoint-safe state."""

from __future__ import annotations

import io
import random

import numpy as np
import torch

from lgrl.rl.seeding import (
    capture_rng_state,
    derive_seed,
    generator_state,
    make_generator,
    restore_rng_state,
    seed_everything,
    seeded_torch,
    set_generator_state,
)


def draws() -> tuple[float, float, float, list[float]]:
    return (
        random.random(),
        random.gauss(0.0, 1.0),
        float(np.random.standard_normal()),
        torch.randn(3).tolist(),
    )


def test_capture_restore_reproduces_draws_through_a_weights_only_checkpoint() -> None:
    seed_everything(123)
    random.gauss(0.0, 1.0)  # leave a cached Gaussian in Python's and NumPy's state
    np.random.standard_normal()
    state = capture_rng_state()
    buffer = io.BytesIO()
    torch.save(state, buffer)
    first = draws()
    draws()  # move on
    buffer.seek(0)
    restore_rng_state(torch.load(buffer, weights_only=True))
    assert draws() == first


def test_seed_everything_is_reproducible() -> None:
    seed_everything(5)
    a = draws()
    seed_everything(5)
    assert draws() == a


def test_derived_seeds_are_stable_and_distinct() -> None:
    # Pinned values: a change to the derivation would silently change every run's random streams.
    assert derive_seed(0, "td3/act") == 3774158918726729897
    assert derive_seed(7, "buffer") == 1560145289270124245
    assert len({derive_seed(s, n) for s in range(3) for n in ("a", "b", "c")}) == 9
    assert 0 <= derive_seed(2**40, "x") < 2**63


def test_generator_state_round_trip() -> None:
    g = make_generator(42)
    state = generator_state(g)
    first = torch.rand(4, generator=g)
    set_generator_state(g, state)
    assert torch.equal(torch.rand(4, generator=g), first)


def test_seeded_torch_is_private() -> None:
    torch.manual_seed(0)
    expected_global = torch.rand(2)
    torch.manual_seed(0)
    with seeded_torch(99):
        inside = torch.rand(2)
    with seeded_torch(99):
        assert torch.equal(torch.rand(2), inside)
    assert torch.equal(torch.rand(2), expected_global)
