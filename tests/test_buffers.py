"""Replay and rollout buffers: circular overwrite, sampling, state round-trips, GAE."""

from __future__ import annotations

import io

import pytest
import torch

from lgrl.rl.buffers import ReplayBuffer, RolloutBuffer, compute_gae


def add_steps(buffer: ReplayBuffer, start: int, n: int) -> None:
    """n transitions whose every field encodes its index start..start+n-1."""
    ids = torch.arange(start, start + n, dtype=torch.float32)
    buffer.add(
        ids[:, None].expand(n, buffer.obs_dim),
        ids[:, None].expand(n, buffer.act_dim),
        ids,
        ids[:, None].expand(n, buffer.obs_dim) + 0.5,
        ids.long() % 2 == 0,
    )


def test_circular_overwrite_keeps_the_newest() -> None:
    buffer = ReplayBuffer(5, obs_dim=2, act_dim=1)
    add_steps(buffer, 0, 3)
    assert (len(buffer), buffer.pos) == (3, 3)
    add_steps(buffer, 3, 4)  # wraps: slots 3, 4, 0, 1
    assert (len(buffer), buffer.pos) == (5, 2)
    assert buffer.reward.tolist() == [5.0, 6.0, 2.0, 3.0, 4.0]
    assert buffer.terminated.tolist() == [False, True, True, False, True]
    add_steps(buffer, 10, 12)  # more than the capacity at once: only the last 5 survive
    assert sorted(buffer.reward.tolist()) == [17.0, 18.0, 19.0, 20.0, 21.0]


def test_sample_shapes_and_contents() -> None:
    buffer = ReplayBuffer(100, obs_dim=3, act_dim=2, seed=1)
    add_steps(buffer, 0, 10)
    batch = buffer.sample(32)
    assert batch.obs.shape == (32, 3) and batch.next_obs.shape == (32, 3)
    assert batch.action.shape == (32, 2)
    assert batch.reward.shape == (32,) and batch.terminated.shape == (32,)
    assert batch.terminated.dtype == torch.float32
    assert (batch.reward < 10).all()  # only filled slots
    assert torch.equal(batch.obs[:, 0], batch.reward)
    assert torch.equal(batch.next_obs[:, 0], batch.reward + 0.5)
    assert torch.equal(batch.terminated, (batch.reward.long() % 2 == 0).float())


def test_empty_buffer_refuses_to_sample() -> None:
    with pytest.raises(RuntimeError, match="empty"):
        ReplayBuffer(4, 1, 1).sample(2)


def test_replay_state_round_trip_gives_same_samples() -> None:
    buffer = ReplayBuffer(8, obs_dim=2, act_dim=1, seed=3)
    add_steps(buffer, 0, 11)
    buffer.sample(4)
    saved = io.BytesIO()
    torch.save(buffer.state_dict(), saved)
    saved.seek(0)
    restored = ReplayBuffer(8, obs_dim=2, act_dim=1, seed=0)
    restored.load_state_dict(torch.load(saved, weights_only=True))
    assert (restored.pos, len(restored)) == (buffer.pos, len(buffer))
    for a, b in zip(buffer.sample(6), restored.sample(6), strict=True):
        assert torch.equal(a, b)
    add_steps(buffer, 20, 3)
    add_steps(restored, 20, 3)
    assert torch.equal(buffer.reward, restored.reward)
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(9, 2, 1).load_state_dict(buffer.state_dict())


def test_partial_buffer_state_holds_only_filled_slots() -> None:
    buffer = ReplayBuffer(100_000, obs_dim=2, act_dim=1)
    add_steps(buffer, 0, 3)
    assert buffer.state_dict()["obs"].shape == (3, 2)
    saved = io.BytesIO()
    torch.save(buffer.state_dict(), saved)
    # The empty slots are not written: the obs storage alone is 800 kB.
    assert saved.tell() < 20_000
    full = ReplayBuffer(4, obs_dim=2, act_dim=1)
    add_steps(full, 0, 4)  # a full buffer's state is the buffer itself, not a second copy
    assert full.state_dict()["obs"].data_ptr() == full.obs.data_ptr()


def test_gae_hand_computed() -> None:
    # gamma 0.9, lambda 0.8: deltas 1.4, 2.35, 3.3; A2 = 3.3, A1 = 2.35 + 0.72 * 3.3 = 4.726,
    # A0 = 1.4 + 0.72 * 4.726 = 4.80272.
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.tensor([[0.5], [1.0], [1.5]])
    next_values = torch.tensor([[1.0], [1.5], [2.0]])
    no = torch.zeros(3, 1, dtype=torch.bool)
    adv, ret = compute_gae(rewards, values, next_values, no, no, 0.9, 0.8)
    torch.testing.assert_close(adv, torch.tensor([[4.80272], [4.726], [3.3]]))
    torch.testing.assert_close(ret, adv + values)

    # Terminated at t=1: no bootstrap, no recursion: A1 = 2 - 1 = 1, A0 = 1.4 + 0.72 = 2.12.
    ended = torch.tensor([[False], [True], [False]])
    adv, _ = compute_gae(rewards, values, next_values, ended, ended, 0.9, 0.8)
    torch.testing.assert_close(adv, torch.tensor([[2.12], [1.0], [3.3]]))

    # Truncated at t=1: bootstraps from V(final obs) but stops the recursion:
    # A1 = 2 + 0.9 * 1.5 - 1 = 2.35, A0 = 1.4 + 0.72 * 2.35 = 3.092.
    adv, _ = compute_gae(rewards, values, next_values, no, ended, 0.9, 0.8)
    torch.testing.assert_close(adv, torch.tensor([[3.092], [2.35], [3.3]]))


def test_rollout_buffer_fills_clears_and_round_trips() -> None:
    rollout = RolloutBuffer(num_steps=2, num_envs=3, obs_dim=2, act_dim=1)
    step = {
        "obs": torch.ones(3, 2),
        "actions": torch.ones(3, 1),
        "logprobs": torch.zeros(3),
        "rewards": torch.ones(3),
        "values": torch.zeros(3),
        "next_values": torch.zeros(3),
        "terminated": torch.zeros(3, dtype=torch.bool),
        "dones": torch.zeros(3, dtype=torch.bool),
    }
    rollout.add(**step)
    state = rollout.state_dict()
    assert all(
        state[name].untyped_storage().nbytes() == state[name].nbytes for name in rollout.FIELDS
    )
    rollout.add(**step)
    assert rollout.full
    with pytest.raises(RuntimeError, match="full"):
        rollout.add(**step)
    restored = RolloutBuffer(2, 3, 2, 1)
    restored.load_state_dict(state)
    assert restored.step == 1 and not restored.full
    adv, _ = restored.advantages(0.9, 0.8)
    assert adv.shape == (1, 3)
    rollout.clear()
    assert rollout.step == 0
    with pytest.raises(ValueError, match="exactly"):
        rollout.add(obs=torch.ones(3, 2))
