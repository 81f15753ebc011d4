"""The batched env layer: shapes, auto-reset semantics, workers, and option errors."""

from __future__ import annotations

import pytest
import torch

from lgrl.envs.batched import make_env
from lgrl.errors import InvalidOptionError, UnknownTaskError

pytestmark = pytest.mark.sim


def test_unknown_task_names_known_tasks() -> None:
    with pytest.raises(UnknownTaskError) as err:
        make_env("NoSuchTask-v1", 1)
    message = str(err.value)
    assert "\n" not in message
    assert "PickCube-v1" in message and "PegInsertionSide-v1" in message


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 1, "backend": "tpu"}, "backend"),
        ({"num_envs": 1, "backend": "gpu"}, "cpu"),
    ],
)
def test_bad_options_fail_with_one_line(kwargs: dict, fragment: str) -> None:
    if kwargs.get("backend") == "gpu" and torch.cuda.is_available():
        pytest.skip("a GPU is present")
    with pytest.raises(InvalidOptionError, match=fragment):
        make_env("PickCube-v1", **kwargs)


def test_two_workers_auto_reset_semantics() -> None:
    steps = 5
    # ignore_terminations: PickCube sometimes spawns its goal on the cube (instant success).
    with make_env("PickCube-v1", 2, max_episode_steps=steps, ignore_terminations=True) as env:
        obs, state = env.reset(seed=7)
        assert obs.shape == (2, env.obs_dim) and obs.dtype == torch.float32
        assert state.tcp_pose.shape == (2, 7)
        assert not torch.equal(state.object_pose("Cube")[0], state.object_pose("Cube")[1])
        hold = torch.zeros(2, 7)
        hold[:, 6] = 1.0
        ever = torch.zeros(2, dtype=torch.bool)
        for t in range(1, steps + 1):
            out = env.step(hold)
            assert out.reward.shape == (2,) and out.done.shape == (2,)
            # The backend keeps success at any step of the episode: once set, it stays set.
            assert out.episode_success.dtype == torch.bool and out.episode_success.shape == (2,)
            assert (out.episode_success >= out.final_state.success).all()
            assert (out.episode_success >= ever).all()
            ever = out.episode_success
            if t < steps:
                assert not out.done.any()
                assert torch.equal(out.final_obs, out.obs)
        # Time limit reached in both envs: they were reset within the step.
        assert out.truncated.all()
        assert not torch.allclose(out.final_obs, out.obs)
        cube_before = out.final_state.object_pose("Cube")[:, :3]
        cube_after = out.state.object_pose("Cube")[:, :3]
        assert (cube_before - cube_after).norm(
            dim=-1
        ).min() > 1e-4, "new episode, new cube position"


def test_seeded_reset_is_reproducible(pick_cube_env) -> None:
    first, _ = pick_cube_env.reset(seed=11)
    again, _ = pick_cube_env.reset(seed=11)
    other, _ = pick_cube_env.reset(seed=12)
    assert torch.equal(first, again)
    assert not torch.equal(first, other)


@pytest.mark.sim
def test_peg_sizes_vary_and_a_seed_fixes_them_whatever_came_before() -> None:
    with make_env("PegInsertionSide-v1", 1, vectorization="sync") as env:
        _, state = env.reset(seed=7)
        first = state["peg_half_size"].clone()
        sizes = {tuple(first[0].tolist())}
        for _ in range(25):  # unseeded resets re-draw every cpu_reconfiguration_freq-th time
            _, state = env.reset()
            sizes.add(tuple(state["peg_half_size"][0].tolist()))
        _, again = env.reset(seed=7)
        assert torch.equal(again["peg_half_size"], first)
        assert len(sizes) >= 3, sizes


def test_episodes_after_a_seeded_reset_do_not_depend_on_what_came_before() -> None:
    """Every episode of an evaluation, the auto-reset ones included, repeats from its seed:
    without a scene rebuild PhysX's contact state from earlier episodes made the same actions
    drift apart at the first grasp, and auto-resets drew poses from the global torch RNG."""
    from lgrl.envs.registry import get_adapter
    from lgrl.planning.store import load_plan
    from lgrl.train.evaluate import evaluate, make_eval_env

    profile = get_adapter("StackCube-v1").profile()
    plan = load_plan("StackCube-v1", expected_task="StackCube-v1")
    with make_eval_env("StackCube-v1", plan, 40, profile.residual, None) as env:
        first = evaluate(env, None, 3, seed=5)
        torch.manual_seed(123)  # anything else in the process that consumes the global RNG
        evaluate(env, None, 2, seed=9)
        again = evaluate(env, None, 3, seed=5)
    assert first.returns == again.returns and first.lengths == again.lengths
    assert len(set(first.returns)) == 3, "three different episodes"


def test_an_env_in_the_learners_process_leaves_its_torch_threads() -> None:
    # A config's torch_threads (`lgrl bench --learner-threads`): a one-env run simulates in
    # the learner's process, and making its env (or an evaluation env) used to reset them to 1.
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        with make_env("PickCube-v1", 1, vectorization="sync") as env:
            env.reset(seed=0)
            assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
