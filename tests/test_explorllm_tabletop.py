"""ExploRLLM tabletop: letters, bowls, the suction primitives, layouts, splits, seeding, speed."""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import pytest
import torch

from lgrl.explorllm.letters import (
    HELDOUT_LETTERS,
    TRAIN_LETTERS,
    footprint_radius,
    points_on_letters,
    stroke_table,
)

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def place_env() -> Iterator[Any]:
    import lgrl.explorllm.tabletop  # noqa: F401  (registers the envs)

    env = gym.make("PlaceLetterInBowl-v1", sim_backend="cpu", layout="NO")
    yield env
    env.close()


def _seed_with_letter(env: Any, letter: str) -> int:
    """The first seed whose episode contains ``letter``."""
    u = env.unwrapped
    for seed in range(100):
        env.reset(seed=seed)
        if letter in [u.letter_name(0, j) for j in range(u.num_letters)]:
            return seed
    raise AssertionError(f"no episode with {letter}")


def test_footprint_of_o_has_a_hole_and_a_rim() -> None:
    strokes, mask = stroke_table(["O"])
    pts = torch.tensor([[[0.0, 0.0], [0.026, 0.0], [0.0, -0.026], [0.05, 0.0]]])
    assert points_on_letters(pts, strokes, mask).tolist() == [[False, True, True, False]]
    assert set(TRAIN_LETTERS).isdisjoint(HELDOUT_LETTERS)
    assert all(footprint_radius(n) < 0.05 for n in TRAIN_LETTERS + HELDOUT_LETTERS)


def test_suction_fails_at_the_o_centre_and_holds_at_its_rim(place_env: Any) -> None:
    u = place_env.unwrapped
    _seed_with_letter(place_env, "O")
    slot = [u.letter_name(0, j) for j in range(3)].index("O")
    x, y, yaw = u.letter_states()[0, slot].tolist()
    before = u.letter_states()[0, slot].clone()

    info = u.execute(0, torch.tensor([x, y]))
    assert bool(info["pick_failed"][0]) and not bool(info["picked"][0])
    assert float(info["tip_height"][0]) == pytest.approx(0.0, abs=1e-6)  # down to the table
    assert int(u.low_level_errors[0]) == 1 and int(u.held[0]) == -1
    assert torch.allclose(u.letter_states()[0, slot], before, atol=1e-3)  # untouched

    rim = torch.tensor([x + 0.026 * math.cos(yaw), y + 0.026 * math.sin(yaw)])
    info = u.execute(0, rim)
    assert bool(info["picked"][0]) and int(info["slot"][0]) == slot
    assert float(info["tip_height"][0]) == pytest.approx(0.01, abs=1e-3)  # on the letter's top
    assert int(u.held[0]) == slot and int(u.low_level_errors[0]) == 1
    assert float(u.letter_poses()[0, slot, 2]) > 0.1  # lifted with the cup
    # A second pick while holding is invalid; a place releases the letter onto the table.
    assert bool(u.execute(0, rim)["invalid"][0])
    info = u.execute(1, torch.tensor([0.0, -0.25]))
    assert bool(info["placed"][0]) and int(u.held[0]) == -1
    assert float(u.letter_poses()[0, slot, 2]) < 0.02


def test_scripted_expert_solves_place_letter_in_bowl_in_two_steps(place_env: Any) -> None:
    from lgrl.explorllm.tabletop import oracle_action

    u = place_env.unwrapped
    for seed in range(3):
        place_env.reset(seed=seed)
        assert u.instruction().startswith("Pick the ")
        _, _, term, _, info = place_env.step(oracle_action(u))
        assert not bool(term[0]) and int(info["held"][0]) == int(u.target_letter[0])
        _, reward, term, _, info = place_env.step(oracle_action(u))
        assert bool(info["success"][0]) and bool(term[0]) and float(reward[0]) == 1.0
        assert int(info["low_level_errors"][0]) == 0


@pytest.mark.parametrize("layout", ["NO", "AO"])
def test_scripted_expert_solves_letters_to_bowls_in_two_steps_per_letter(layout: str) -> None:
    from lgrl.explorllm.tabletop import oracle_action

    env = gym.make("LettersToBowls-v1", sim_backend="cpu", layout=layout, reward_mode="dense")
    u = env.unwrapped
    try:
        env.reset(seed=3)
        assert u.instruction() == "Put all letters in the bowl of the corresponding color"
        # Each letter is coloured like the bowl it belongs in.
        rows = torch.arange(u.num_letters)
        assert torch.equal(u.letter_colors[0], u.bowl_colors[0, u.letter_to_bowl[0, rows]])
        rewards = []
        for step in range(2 * u.num_letters):
            _, reward, term, _, info = env.step(oracle_action(u))
            rewards.append(float(reward[0]))
            assert bool(term[0]) == (step == 2 * u.num_letters - 1)
        assert bool(info["success"][0]) and int(info["num_correct"][0]) == u.num_letters
        # The dense part: a third for each letter placed (picks earn nothing), +1 on success.
        third = 1 / u.num_letters
        expected = [0.0, third] * (u.num_letters - 1) + [0.0, third + 1.0]
        assert rewards == pytest.approx(expected, abs=1e-6)
    finally:
        env.close()


def test_taking_a_placed_letter_out_costs_what_placing_it_earned() -> None:
    from lgrl.explorllm.tabletop import grasp_points, oracle_action

    env = gym.make("LettersToBowls-v1", sim_backend="cpu", layout="NO", reward_mode="dense")
    u = env.unwrapped
    try:
        env.reset(seed=3)
        env.step(oracle_action(u))
        slot = u.held.clone()
        _, placed, *_ = env.step(oracle_action(u))
        xy = grasp_points(u, slot)
        _, taken, *_, info = env.step(torch.cat([torch.zeros(1, 1), xy], dim=1))
        assert int(info["held"][0]) == int(slot[0])
        assert float(placed[0]) == pytest.approx(1 / u.num_letters, abs=1e-6)
        assert float(taken[0]) == pytest.approx(-1 / u.num_letters, abs=1e-6)
    finally:
        env.close()


def test_no_layouts_have_no_overlaps(place_env: Any) -> None:
    u = place_env.unwrapped
    for seed in range(8):
        place_env.reset(seed=seed)
        xy = torch.cat([u.bowl_positions()[0, :, :2], u.letter_states()[0, :, :2]])
        radii = [u.bowl_outer_radius] * 3 + [
            footprint_radius(u.letter_name(0, j)) for j in range(3)
        ]
        for i in range(6):
            for j in range(i + 1, 6):
                assert float((xy[i] - xy[j]).norm()) >= radii[i] + radii[j]
        assert float(xy.abs().max()) <= u.workspace_half


def test_heldout_split_uses_only_heldout_letters_and_colors() -> None:
    from lgrl.explorllm.tabletop import HELDOUT_COLORS

    env = gym.make("PlaceLetterInBowl-v1", sim_backend="cpu", split="heldout")
    u = env.unwrapped
    try:
        for seed in range(4):
            env.reset(seed=seed)
            names = {u.letter_name(0, j) for j in range(3)}
            colors = {u.color_name(c) for c in torch.cat([u.letter_colors[0], u.bowl_colors[0]])}
            assert names <= set(HELDOUT_LETTERS) and colors <= set(HELDOUT_COLORS)
    finally:
        env.close()
    with pytest.raises(ValueError):
        gym.make("PlaceLetterInBowl-v1", sim_backend="cpu", split="test")


def test_a_seed_fixes_the_episode(place_env: Any) -> None:
    u = place_env.unwrapped

    def snapshot(seed: int) -> list[torch.Tensor]:
        place_env.reset(seed=seed)
        return [
            u.letter_ids.clone(),
            u.letter_colors.clone(),
            u.bowl_colors.clone(),
            u.command().clone(),
            u.letter_states().clone(),
            u.bowl_positions().clone(),
        ]

    a, b, c = snapshot(11), snapshot(11), snapshot(12)
    assert all(torch.allclose(x.float(), y.float()) for x, y in zip(a, b, strict=True))
    assert not torch.allclose(a[4], c[4])


def test_camera_helpers_match_the_rendered_depth(place_env: Any) -> None:
    from lgrl.explorllm.letters import LETTERS
    from lgrl.explorllm.tabletop import CAMERA

    u = place_env.unwrapped
    obs, _ = place_env.reset(seed=5)
    depth = obs["sensor_data"][CAMERA]["depth"][0, ..., 0].float() / 1000.0  # mm -> m
    assert depth.shape == (u.camera_size, u.camera_size)
    points = []  # the middle of each letter's first stroke, in the world
    for j in range(3):
        stroke = LETTERS[u.letter_name(0, j)][0]
        x, y, yaw = u.letter_states()[0, j].tolist()
        c, s = math.cos(yaw), math.sin(yaw)
        points.append([x + c * stroke.cx - s * stroke.cy, y + s * stroke.cx + c * stroke.cy])
    xy = torch.tensor([points])  # (1, 3, 2)
    uv = u.xy_to_pixel(xy, z=0.01)  # the letters' top faces
    assert torch.allclose(u.pixel_to_xy(uv, z=0.01), xy, atol=1e-5)
    cam_height = float(u.pixel_to_world(uv, torch.zeros(1, 3))[0, 0, 2])
    for col, row in uv[0].floor().long().tolist():
        assert float(depth[row, col]) == pytest.approx(cam_height - 0.01, abs=0.004)
    table_uv = u.xy_to_pixel(torch.tensor([[[0.27, 0.27]]]))[0, 0].floor().long()
    assert float(depth[table_uv[1], table_uv[0]]) == pytest.approx(cam_height, abs=0.004)
