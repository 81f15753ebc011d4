"""Motion-planning demos for RLPD: generated through the CLI (2 PickCube demos), replayed in a fresh
env, checked on load (corrupt, truncated, edited, wrong-task files) and loaded into a buffer."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from cli_helpers import error_lines, run_lgrl
from lgrl.demos import DemoFileError, DemoSet, demo_replay_buffer, fill_replay_buffer, load_demos
from lgrl.demos.storage import ARRAY_NAMES, save_demos
from lgrl.envs.batched import make_env
from lgrl.errors import InvalidOptionError
from lgrl.rl.buffers import ReplayBuffer

pytestmark = pytest.mark.sim

TASK = "PickCube-v1"
N = 2
#: The fixture's demos must fit this many control steps (PickCube's take 47-84).
FITS = 80


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demos") / "pick.npz"
    proc = run_lgrl(
        "demos", TASK, "--n", str(N), "--seed", "0", "--max-steps", str(FITS), "--out", str(out)
    )
    assert proc.returncode == 0, proc.stderr
    assert f"kept {N}/" in proc.stdout and str(out) in proc.stdout
    return out


@pytest.fixture(scope="module")
def demos(demo_file: Path) -> DemoSet:
    return load_demos(demo_file, task=TASK)


def one_line_error(path: Path, **kwargs: object) -> str:
    with pytest.raises(DemoFileError) as err:
        load_demos(path, **kwargs)  # type: ignore[arg-type]
    message = str(err.value)
    assert "\n" not in message
    return message


def test_kept_demos_succeed_when_replayed_in_a_fresh_env(demos: DemoSet) -> None:
    """The honest check of the conversion: the stored actions alone, from the stored seed, solve
    the task in the agents' env (sparse reward, as the sparse baseline makes it) and reproduce the
    stored observations and rewards."""
    steps = demos.metadata["replay_max_episode_steps"]
    with make_env(TASK, 1, max_episode_steps=steps) as env:
        for seed, rows in zip(demos.seeds, demos.episode_slices(), strict=True):
            obs, _ = env.reset(seed=seed)
            np.testing.assert_allclose(obs[0].numpy(), demos.obs[rows.start], atol=1e-5)
            rewards, ended = [], []
            for action in demos.action[rows]:
                result = env.step(torch.from_numpy(action)[None])
                rewards.append(float(result.reward[0]))
                ended.append(bool(result.terminated[0]))
            assert ended[-1] and not any(ended[:-1])
            assert float(result.final_state["success"][0]) == 1.0
            np.testing.assert_allclose(result.final_obs[0].numpy(), demos.next_obs[rows.stop - 1])
            np.testing.assert_array_equal(rewards, demos.reward_sparse[rows])


def test_shapes_and_metadata(demos: DemoSet, pick_cube_env) -> None:
    t = len(demos)
    assert demos.obs.shape == demos.next_obs.shape == (t, pick_cube_env.obs_dim)
    assert demos.action.shape == (t, pick_cube_env.action_dim) == (t, 7)
    assert demos.obs.dtype == np.float32 and demos.terminated.dtype == np.bool_
    assert np.abs(demos.action).max() <= 1.0
    meta = demos.metadata
    assert meta["task"] == TASK and meta["control_mode"] == "pd_ee_delta_pose"
    assert (meta["obs_dim"], meta["action_dim"]) == (pick_cube_env.obs_dim, 7)
    assert meta["kept"] == N == len(demos.seeds) and meta["attempted"] >= N
    assert sum(demos.episode_lengths) == t and len(demos.episode_lengths) == N
    assert meta["versions"]["mani_skill"] == "3.0.1" and meta["versions"]["lgrl"]
    assert len(meta["sha256"]) == 64
    for rows in demos.episode_slices():
        # Episodes are consecutive: each obs is the previous next_obs; only the last step ends.
        np.testing.assert_array_equal(demos.obs[rows][1:], demos.next_obs[rows][:-1])
        assert demos.terminated[rows].tolist() == [False] * (rows.stop - rows.start - 1) + [True]
        assert demos.reward_sparse[rows][-1] == 1.0 == demos.reward_sparse[rows].sum()
        assert demos.reward_dense[rows].min() >= 0.0 and demos.reward_dense[rows].max() <= 1.0
    assert not demos.truncated.any()


def test_save_load_round_trip(demos: DemoSet, tmp_path: Path) -> None:
    copy = load_demos(save_demos(tmp_path / "copy.npz", demos))
    for name in ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(copy, name), getattr(demos, name))
    assert copy.metadata == demos.metadata


@pytest.mark.parametrize("where", [0.0, 0.001, 0.1, 0.5, 0.9, 0.999, 1.0])
def test_a_corrupted_byte_fails_with_one_line(
    demo_file: Path, tmp_path: Path, where: float
) -> None:
    """Anywhere: in the arrays, in zip headers the reader ignores, in the trailing checksum."""
    data = bytearray(demo_file.read_bytes())
    data[min(int(len(data) * where), len(data) - 1)] ^= 0xFF
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(data))
    message = one_line_error(bad)
    assert str(bad) in message and "lgrl demos" in message


def test_a_truncated_file_fails_with_one_line(demo_file: Path, tmp_path: Path) -> None:
    data = demo_file.read_bytes()
    bad = tmp_path / "short.npz"
    bad.write_bytes(data[: len(data) // 2])
    message = one_line_error(bad)
    assert "truncated or corrupt" in message and "lgrl demos" in message


def test_edited_arrays_fail_the_checksum(demo_file: Path, tmp_path: Path) -> None:
    """A well-formed zip whose data changed (e.g. rewritten by hand) passes every CRC; only the
    checksum can catch it."""
    with np.load(demo_file) as z:
        arrays = {name: z[name] for name in z.files}
    arrays["reward_dense"] = arrays["reward_dense"] + 1.0
    edited = tmp_path / "edited.npz"
    np.savez(edited, **arrays)
    assert zipfile.is_zipfile(edited)
    assert "checksum" in one_line_error(edited)


def test_a_wrong_task_or_wrong_dims_fail_with_one_line(demo_file: Path) -> None:
    message = one_line_error(demo_file, task="StackCube-v1")
    assert TASK in message and "lgrl demos StackCube-v1" in message
    obs_dim = json.loads(str(np.load(demo_file)["meta"]))["obs_dim"]
    assert "obs/action dims" in one_line_error(demo_file, task=TASK, obs_dim=obs_dim + 1)
    assert "no demo file" in one_line_error(demo_file.with_name("absent.npz"))


def test_buffer_filling_gives_every_transition(demos: DemoSet) -> None:
    buffer = demo_replay_buffer(demos, reward="dense")
    assert len(buffer) == buffer.capacity == len(demos)
    assert int(buffer.terminated.sum()) == N
    torch.testing.assert_close(buffer.reward, torch.from_numpy(demos.reward_dense))
    torch.testing.assert_close(buffer.obs, torch.from_numpy(demos.obs))

    online = ReplayBuffer(len(demos) + 10, demos.obs_dim, demos.action_dim)
    assert fill_replay_buffer(online, demos) == len(demos) == len(online)
    assert float(online.reward.sum()) == N  # sparse: 1 on each episode's last step
    with pytest.raises(InvalidOptionError, match="room for 10"):
        fill_replay_buffer(online, demos)
    with pytest.raises(DemoFileError, match="dims"):
        fill_replay_buffer(ReplayBuffer(100, demos.obs_dim + 1, 7), demos)


def test_cli_unknown_task_exits_2_with_one_line() -> None:
    proc = run_lgrl("demos", "NoSuchTask-v1", "--n", "1")
    assert proc.returncode == 2
    (line,) = error_lines(proc)
    assert "NoSuchTask-v1" in line
    assert all(t in line for t in ("PickCube-v1", "StackCube-v1", "PegInsertionSide-v1"))


def test_within_horizon_keeps_the_demos_that_fit_and_refuses_when_none_does() -> None:
    import numpy as np

    from lgrl.demos.storage import DemoFileError, DemoSet, within_horizon

    lengths = [3, 5, 2]
    n = sum(lengths)
    rows = np.arange(n, dtype=np.float32)[:, None]
    demos = DemoSet(
        obs=rows,
        action=rows,
        reward_sparse=np.zeros(n),
        reward_dense=np.zeros(n),
        next_obs=rows + 1,
        terminated=np.zeros(n, dtype=bool),
        truncated=np.zeros(n, dtype=bool),
        metadata={"task": "T", "episode_lengths": lengths, "seeds": [7, 8, 9], "sha256": "x"},
    )
    fit = within_horizon(demos, 3)
    assert fit.episode_lengths == [3, 2] and fit.seeds == [7, 9]
    assert fit.obs[:, 0].tolist() == [0, 1, 2, 8, 9]
    assert within_horizon(demos, 5) is demos
    with pytest.raises(DemoFileError, match="none of the 3 demos .* fits a 1-step episode"):
        within_horizon(demos, 1)


def test_kept_demos_fit_the_requested_episode_length(demos: DemoSet) -> None:
    assert all(n <= FITS for n in demos.episode_lengths)
    assert demos.metadata["kept_at_most_steps"] == FITS


def test_no_demo_fitting_writes_nothing_and_says_why(tmp_path: Path) -> None:
    out = tmp_path / "short.npz"
    proc = run_lgrl(
        "demos", TASK, "--n", "1", "--max-steps", "5", "--max-attempts", "1", "--out", str(out)
    )
    assert proc.returncode != 0 and not out.exists()
    line = proc.stderr.strip().splitlines()[-1]  # after the progress bar
    assert (
        line.startswith("lgrl demos: error: kept 0 of 1")
        and "(too long 1)" in line
        and "--max-steps" in line
    )
