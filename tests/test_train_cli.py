"""``lgrl train`` / ``lgrl eval`` end to end: kill -9 and resume, and one-line errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch

from cli_helpers import LGRL, error_lines, run_lgrl, signal_once_training
from lgrl.planning.store import shipped_plan_path

pytestmark = pytest.mark.sim

SHORT = [
    "--num-envs", "1", "--eval-every", "200", "--eval-episodes", "1", "--final-eval-episodes", "2",
    "--learning-starts", "60", "--video-episodes", "0",
]  # fmt: skip


def _checkpoint_step(run: Path) -> int:
    return int(torch.load(run / "checkpoints" / "last.pt", weights_only=True)["step"])


@pytest.mark.parametrize("save_buffer", [False, True])
def test_kill_9_then_resume_continues_from_the_checkpoint(
    tmp_path: Path, save_buffer: bool
) -> None:
    run = tmp_path / "run"
    args = [
        "train",
        "PickCube-v1",
        *(["--save-buffer"] if save_buffer else []),
        "--steps",
        "600",
        "--checkpoint-every",
        "100",
        "--out",
        str(run),
        *SHORT,
    ]
    proc = subprocess.Popen(
        [str(LGRL), *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline:
            if (run / "checkpoints" / "last.pt").exists() and _checkpoint_step(run) >= 200:
                break
            assert proc.poll() is None, "training ended before it could be killed"
            time.sleep(0.5)
        else:
            pytest.fail("no checkpoint at step >= 200 within 240 s")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    saved = _checkpoint_step(run)
    assert 200 <= saved < 600 and not (run / "result.json").exists()

    resumed = run_lgrl("train", "PickCube-v1", "--out", str(run), "--resume", "--json")
    assert resumed.returncode == 0, resumed.stderr
    assert f"from its checkpoint at step {saved}" in resumed.stderr
    assert ("holds no replay buffer" in resumed.stderr) is not save_buffer
    result = json.loads(resumed.stdout.strip().splitlines()[-1])
    assert result["steps"] == 600
    steps = [
        float(line.split(",")[0]) for line in (run / "metrics.csv").read_text().splitlines()[1:]
    ]
    assert steps == sorted(steps) and steps[-1] == 600
    starts = json.loads((run / "provenance.json").read_text())
    assert len(starts) == 2, "one provenance record for the start, one for the resume"
    assert starts[0]["git_commit"] == starts[1]["git_commit"] and starts[0]["torch"]
    assert [s["resume"] for s in starts] == [False, True]
    assert starts[1]["resumed_from_step"] == saved
    assert starts[1]["experience_restored"] is save_buffer

    evaluated = run_lgrl("eval", "PickCube-v1", "--policy", str(run), "--episodes", "2", "--json")
    assert evaluated.returncode == 0, evaluated.stderr
    summary = json.loads(evaluated.stdout)
    assert summary["episodes"] == 2 and 0.0 <= summary["success_rate"] <= 1.0


@pytest.mark.parametrize(
    ("signum", "num_envs", "to_group"),
    # A scheduler's notice to the learner; Ctrl-C; `timeout`, `docker stop` or SLURM's SIGTERM
    # to the whole process group.
    [(signal.SIGTERM, 1, False), (signal.SIGINT, 2, True), (signal.SIGTERM, 2, True)],
)
def test_a_stop_signal_checkpoints_at_the_step_reached_and_the_resume_goes_on_from_it(
    tmp_path: Path, signum: signal.Signals, num_envs: int, to_group: bool
) -> None:
    """No periodic checkpoint falls in the run, so every step kept is the stop's checkpoint.
    A signal to the process group reaches the simulator workers too: they leave it to the
    learner."""
    run = tmp_path / "run"
    args = ["train", "PickCube-v1", "--steps", "100000", "--checkpoint-every", "100000"]
    args += [*SHORT, "--eval-every", "100000", "--num-envs", str(num_envs), "--out", str(run)]
    code, err = signal_once_training(args, run / "metrics.csv", signum, to_group)
    assert code == 128 + signum, err[-2000:]
    last = err.strip().splitlines()[-1]
    stopped_at = _checkpoint_step(run)
    assert stopped_at > 0 and last.startswith("lgrl train: error: stopped by ")
    assert f"{signum.name} at env step {stopped_at}, its checkpoint written" in last
    assert last.endswith("go on with the same command and --resume")
    assert not (run / "result.json").exists()
    resumed = run_lgrl(
        "train", "PickCube-v1", "--out", str(run), "--resume", "--steps", str(stopped_at + 40),
        "--json",
    )  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert f"from its checkpoint at step {stopped_at}" in resumed.stderr
    assert json.loads(resumed.stdout.strip().splitlines()[-1])["steps"] >= stopped_at + 40


@pytest.mark.sim
def test_an_error_mid_training_is_a_line_of_its_own_after_the_progress_bar(tmp_path: Path) -> None:
    """A reward that turns NaN once the run meets a real state (the cube resting on the table)."""
    reward = tmp_path / "nan_on_the_table.py"
    reward.write_text(
        "import numpy as np\n\n\ndef compute_dense_reward(env, action):\n"
        "    z = env.cube.centroid[:, 2]\n"
        "    return np.where(z < 0.03, np.nan, 1.0) * np.ones_like(z)\n"
    )
    proc = run_lgrl(
        "train", "PickCube-v1", "--method", "text2reward", "--reward-file", str(reward),
        "--steps", "100", *SHORT, "--out", str(tmp_path / "run"),
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("lgrl train: error: reward code returned NaN"), last


def test_existing_run_without_resume_is_refused(tmp_path: Path) -> None:
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "last.pt").write_bytes(b"x")
    proc = run_lgrl("train", "PickCube-v1", "--out", str(tmp_path), *SHORT)
    assert proc.returncode == 2
    lines = error_lines(proc)
    assert len(lines) == 1 and "--resume" in lines[0]


def test_a_malformed_plan_file_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text('{"task": "PickCube-v1", "primitives": [')
    out = tmp_path / "run"
    proc = run_lgrl("train", "PickCube-v1", "--plan", str(plan), "--out", str(out), *SHORT)
    assert proc.returncode == 2
    lines = error_lines(proc)
    assert len(lines) == 1 and "is not JSON" in lines[0] and str(plan) in lines[0]
    assert not out.exists()


def test_a_resume_from_a_corrupt_checkpoint_is_refused_and_records_no_start(
    tmp_path: Path,
) -> None:
    """The checkpoint is read before the resume's provenance record is written: a refused
    resume leaves provenance.json as it was."""
    out = tmp_path / "run"
    dry = run_lgrl("train", "PickCube-v1", "--out", str(out), "--dry-run", "--json", *SHORT)
    assert dry.returncode == 0, dry.stderr
    (out / "checkpoints").mkdir(parents=True)
    (out / "config.json").write_text(dry.stdout)
    starts = json.dumps([{"git_commit": "abc", "resume": False}])
    (out / "provenance.json").write_text(starts)
    (out / "checkpoints" / "last.pt").write_bytes(b"not a checkpoint")
    proc = run_lgrl("train", "PickCube-v1", "--out", str(out), "--resume")
    assert proc.returncode == 2
    lines = error_lines(proc)
    assert len(lines) == 1 and "corrupt" in lines[0], proc.stderr
    assert (out / "provenance.json").read_text() == starts


def test_eval_of_a_checkpoint_that_does_not_fit_its_config_fails_with_one_line(
    tmp_path: Path,
) -> None:
    out = tmp_path / "run"
    dry = run_lgrl("train", "PickCube-v1", "--out", str(out), "--dry-run", "--json")
    assert dry.returncode == 0, dry.stderr
    (out / "checkpoints").mkdir(parents=True)
    (out / "config.json").write_text(dry.stdout)  # a TD3 run
    (out / "plan.json").write_text(shipped_plan_path("PickCube-v1").read_text())
    agent = {"algo": "sac", "obs_dim": 42, "act_dim": 7}
    torch.save({"agent": agent, "selector": None}, out / "checkpoints" / "last.pt")
    proc = run_lgrl("eval", "PickCube-v1", "--policy", str(out), "--episodes", "1")
    assert proc.returncode == 2, proc.stderr
    lines = error_lines(proc)
    assert len(lines) == 1 and "does not fit the run its config.json describes" in lines[0]


@pytest.mark.parametrize(
    "damage", ["missing", "no_checkpoint", "corrupt_checkpoint", "corrupt_config"]
)
def test_eval_on_a_bad_run_directory_fails_with_one_line(tmp_path: Path, damage: str) -> None:
    run = tmp_path / "run"
    if damage != "missing":
        run.mkdir()
        (run / "config.json").write_text(json.dumps({"task": "PickCube-v1"}))
        (run / "plan.json").write_text("{}")
    if damage == "corrupt_checkpoint":
        (run / "checkpoints").mkdir()
        (run / "checkpoints" / "last.pt").write_bytes(b"not a checkpoint")
    if damage == "corrupt_config":
        (run / "config.json").write_text("{ truncated")
    proc = run_lgrl("eval", "PickCube-v1", "--policy", str(run))
    assert proc.returncode == 2, proc.stderr
    lines = error_lines(proc)
    assert len(lines) == 1, proc.stderr
    assert str(run) in lines[0] or "run" in lines[0]


def test_eval_base_policy_json() -> None:
    proc = run_lgrl("eval", "PickCube-v1", "--policy", "base", "--episodes", "3", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["episodes"] == 3 and summary["policy"] == "base"


def test_eval_per_episode_says_where_each_episode_ended(tmp_path: Path) -> None:
    """GPT-4o's StackCube plan puts cube A's centre on cube B's: the guarded descent presses A onto
    B and the arm stops there. Each episode's line names that phase and the stall."""
    lines = tmp_path / "episodes.jsonl"
    proc = run_lgrl(
        "eval", "StackCube-v1", "--policy", "base", "--plan-set", "gpt4o", "--episodes", "2",
        "--per-episode", str(lines), "--json",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    episodes = [json.loads(line) for line in lines.read_text().splitlines()]
    assert [e["episode"] for e in episodes] == [0, 1] and summary["stalled"] == 2
    for e in episodes:
        assert not e["success"] and e["stalled"] and e["chosen"] == [0, 0]
        assert e["unreachable_steps"] == 0  # pressed onto cube B: blocked, not out of reach
        assert e["length"] == summary["episode_steps"]
        assert e["ended_in"] == {
            "primitive": 1,
            "call": "transport(CubeA, CubeB, mode=PLACE)",
            "phase": "APPROACH",
        }
    # The reference plan succeeds: no stall, and stdout carries the lines before the summary.
    proc = run_lgrl("eval", "PickCube-v1", "--policy", "base", "--episodes", "1", "--per-episode")
    assert proc.returncode == 0, proc.stderr
    first, summary_line = proc.stdout.splitlines()
    record = json.loads(first)
    assert record["success"] and not record["stalled"] and "ended_in" in record
    assert summary_line.startswith("PickCube-v1 (base): success 1.00 over 1 episodes")


def test_eval_videos_of_failures_only(tmp_path: Path) -> None:
    """PickCube's reference plan succeeds: asking for failures' videos writes none."""
    proc = run_lgrl(
        "eval", "PickCube-v1", "--policy", "base", "--episodes", "1", "--video", str(tmp_path),
        "--video-failures", "--json",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["success_rate"] == 1.0 and summary["videos"] == [] and summary["video"] is None
    assert not list(tmp_path.glob("*.mp4"))
    proc = run_lgrl("eval", "PickCube-v1", "--policy", "base", "--video-failures")
    assert proc.returncode == 2 and "go with --video DIR" in error_lines(proc)[0]


def test_eval_base_policy_with_one_fixed_alternative() -> None:
    proc = run_lgrl(
        "eval", "PegInsertionSide-v1", "--policy", "base", "--alternative", "0:1",
        "--episodes", "2", "--json",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["alternatives"] == {"0": 1} and summary["episodes"] == 2
    # Success per chosen alternative: all episodes took the pinned near-end grasp.
    (row,) = summary["by_alternative"]
    assert (row["primitive"], row["alternative"], row["episodes"]) == (0, 1, 2)
    assert row["description"].startswith("grasp the peg from above close to its end")
    assert row["success_rate"] in (0.0, 0.5, 1.0)


def test_eval_reports_success_per_alternative_drawn_uniformly() -> None:
    proc = run_lgrl(
        "eval", "PegInsertionSide-v1", "--policy", "base", "--episodes", "4", "--json"
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout)["by_alternative"]
    assert sum(r["episodes"] for r in rows) == 4 and {r["primitive"] for r in rows} == {0}
    assert {r["alternative"] for r in rows} <= {0, 1}


@pytest.mark.parametrize(
    ("spec", "message"),
    [("0:5", "primitive 0 has alternatives 0..1"), ("3:0", "primitives 0..1"), ("x", "J:I")],
)
def test_eval_rejects_an_impossible_alternative(spec: str, message: str) -> None:
    proc = run_lgrl("eval", "PegInsertionSide-v1", "--policy", "base", "--alternative", spec)
    assert proc.returncode == 2
    lines = error_lines(proc)
    assert len(lines) == 1 and message in lines[0], proc.stderr
