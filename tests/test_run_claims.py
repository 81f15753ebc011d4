"""A run claims its folder: it never writes over files that are no run of its own, a second
process writing the same folder is refused naming the first, and a stop signal is answered
within seconds however long the learner's updates or an evaluation take."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import torch

from cli_helpers import LGRL
from lgrl.cli.main import main
from lgrl.errors import InvalidOptionError
from lgrl.rl import TD3Config, make_agent
from lgrl.rl.off_policy import OffPolicyAgent
from lgrl.train import rundir, trainer
from lgrl.train.config import TrainConfig
from lgrl.train.rundir import RunDir, RunDirError
from lgrl.train.stopping import StopRequest
from lgrl.train.trainer import validate

QUICK = ["--steps", "20", "--eval-episodes", "1", "--final-eval-episodes", "1"]


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    return lines[0]


# ------------------------------------------------------------------ 1: a user's files
def test_a_folder_with_files_but_no_run_is_not_overwritten(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "d"
    out.mkdir()
    (out / "config.json").write_text("mine\n")
    assert main(["train", "PickCube-v1", *QUICK, "--out", str(out)]) == 2
    line = error_line(capsys)
    assert f"{out} holds files but no run (config.json)" in line and "--overwrite" in line
    assert (out / "config.json").read_text() == "mine\n"
    assert sorted(p.name for p in out.iterdir()) == ["config.json"], "no lock file left behind"


def test_overwrite_removes_a_runs_own_files_and_nothing_else(tmp_path: Path) -> None:
    run = RunDir(tmp_path / "d")
    for path in (run.config, run.metrics, run.checkpoint, run.tensorboard / "events"):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("old")
    (run.root / "notes.txt").write_text("mine")
    with pytest.raises(RunDirError, match="already holds a run; pass --resume, --overwrite"):
        run.check_start(resume=False)
    run.check_start(resume=False, overwrite=True)
    run.start({"task": "PickCube-v1"}, overwrite=True)
    assert sorted(p.name for p in run.root.iterdir()) == [
        "config.json",
        "notes.txt",
        "provenance.json",
    ]
    assert json.loads(run.config.read_text()) == {"task": "PickCube-v1"}


def test_resume_and_overwrite_together_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["train", "PickCube-v1", "--out", str(tmp_path), "--resume", "--overwrite"]
    assert main(args) == 2
    assert "give one of them" in error_line(capsys)


# ------------------------------------------------------------------ 2: two writers
HOLD = (
    "import sys, time\n"
    "from lgrl.train.rundir import RunDir\n"
    "claim = RunDir(sys.argv[1]).claim()\n"
    "print('held', flush=True)\n"
    "time.sleep(120)\n"
)


def test_a_second_training_into_a_claimed_folder_is_refused_naming_the_holder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        assert main(["train", "PickCube-v1", *QUICK, "--out", str(out)]) == 2
        line = error_line(capsys)
        assert f"{out} is being written by another process (pid {holder.pid})" in line, line
        assert sorted(p.name for p in out.iterdir()) == [rundir.LOCK_NAME], "nothing else written"
    finally:
        holder.kill()  # SIGKILL: the kernel drops the lock all the same
        holder.wait()
    claim = RunDir(out).claim()  # free again: a lock file left by a killed process is no claim
    claim.release()
    assert list(out.iterdir()) == [], "a released claim leaves no lock file"


@pytest.mark.sim
def test_two_trainings_into_one_folder_the_second_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ["train", "PickCube-v1", *QUICK, "--num-envs", "1", "--video-episodes", "0"]
    first = subprocess.Popen(
        [str(LGRL), *args, "--out", str(out), "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not (out / rundir.LOCK_NAME).exists():
            assert first.poll() is None and time.monotonic() < deadline, "the first never started"
            time.sleep(0.1)
        second = subprocess.run(
            [str(LGRL), *args, "--out", str(out)], capture_output=True, text=True, timeout=120
        )
        _, stderr = first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert second.returncode == 2
    assert f"{out} is being written by another process (pid {first.pid})" in second.stderr
    assert first.returncode == 0, stderr
    starts = json.loads((out / "provenance.json").read_text())
    assert len(starts) == 1, "one start recorded: the refused one wrote nothing"
    assert len(list((out / "tb").iterdir())) == 1, "one TensorBoard event file"
    assert not (out / rundir.LOCK_NAME).exists(), "the claim is given up at the end"


def test_a_claim_gives_up_the_folders_it_made_when_nothing_was_written(tmp_path: Path) -> None:
    run = RunDir(tmp_path / "runs" / "r")
    run.claim().release()
    assert list(tmp_path.iterdir()) == []


def test_a_claim_is_exclusive_within_one_process_too(tmp_path: Path) -> None:
    run = RunDir(tmp_path / "run")
    with run.claimed():
        with pytest.raises(RunDirError, match=r"another process \(pid \d+\)"):
            run.claim()
        (run.root / "config.json").write_text("{}")
    assert sorted(p.name for p in run.root.iterdir()) == ["config.json"]
    with run.claimed():  # released: claimed again at once
        pass


# ------------------------------------------------------------------ 3: stop within a bound
def test_utd_has_an_upper_bound(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "PickCube-v1", "--utd", "5000", "--out", str(tmp_path / "r")]) == 2
    assert "5000 is above 100; give 100 or less" in error_line(capsys)
    bench = ["bench", "sample-efficiency", "--out", str(tmp_path / "b"), "--utd", "1e4"]
    assert main([*bench, "--steps", "10"]) == 2
    assert "10000 is above 100" in error_line(capsys)
    explorllm = ["train", "PlaceLetterInBowl-v1", "--method", "explorllm"]
    assert main([*explorllm, "--updates-per-step", "500", "--out", str(tmp_path / "e")]) == 2
    assert "500 is above 100" in error_line(capsys)
    with pytest.raises(InvalidOptionError, match="utd-ratio must be <= 100, got 5000"):
        validate(TrainConfig(task="PickCube-v1", utd_ratio=5000.0))
    assert not any(tmp_path.iterdir())


def _td3(utd: float, updates_per_call: int | None) -> OffPolicyAgent:
    config = TD3Config(
        utd_ratio=utd, learning_starts=0, batch_size=32, hidden_sizes=(64, 64), seed=3
    )
    agent = make_agent("td3", 5, 2, config)
    assert isinstance(agent, OffPolicyAgent)
    agent.max_updates_per_call = updates_per_call
    generator = torch.Generator().manual_seed(0)
    obs = torch.randn(8, 5, generator=generator)
    agent.observe(
        obs,
        agent.act(obs),
        torch.randn(8, generator=generator),
        torch.randn(8, 5, generator=generator),
        torch.zeros(8, dtype=torch.bool),
        torch.zeros(8, dtype=torch.bool),
    )
    return agent


def test_a_stop_signal_ends_the_learners_updates_within_a_bound() -> None:
    """With --utd 5000 one env step owes 40,000 gradient steps (minutes); a stop signal is
    answered between calls of UPDATES_PER_CALL of them, and the rest stays owed."""
    agent = _td3(utd=5000.0, updates_per_call=trainer.UPDATES_PER_CALL)
    stop = StopRequest()
    timer = threading.Timer(0.5, lambda: setattr(stop, "signum", signal.SIGTERM))
    started = time.monotonic()
    timer.start()
    trainer.learn_due_updates(agent, stop)
    took = time.monotonic() - started
    assert took < 5.0, f"the stop waited {took:.1f} s for the learner"
    assert agent.ready_to_update(), "the updates not taken are still due"
    assert 0 < agent.num_critic_updates < 40_000  # type: ignore[attr-defined]


def test_updates_taken_a_few_per_call_are_the_updates_taken_at_once() -> None:
    whole, chunked = _td3(utd=5.0, updates_per_call=None), _td3(utd=5.0, updates_per_call=16)
    whole.update()
    trainer.learn_due_updates(chunked)
    assert whole.num_critic_updates == chunked.num_critic_updates == 40  # type: ignore[attr-defined]
    for a, b in zip(whole.actor.parameters(), chunked.actor.parameters(), strict=True):  # type: ignore[attr-defined]
        assert torch.equal(a, b)


@pytest.mark.sim
def test_a_stop_signal_during_an_evaluation_is_answered_within_seconds(tmp_path: Path) -> None:
    """The LLM-only measurement before training runs 20 episodes (tens of seconds on a CPU); a
    SIGTERM in it is answered at the next env step, with a checkpoint the resume goes on from."""
    out = tmp_path / "run"
    args = ["train", "PickCube-v1", "--num-envs", "1", "--eval-episodes", "20", "--out", str(out)]
    proc = subprocess.Popen(
        [str(LGRL), *args], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True
    )
    try:
        deadline = time.monotonic() + 240
        while not (out / "plan.json").exists():  # written just before the measurement starts
            assert proc.poll() is None and time.monotonic() < deadline, "training never started"
            time.sleep(0.2)
        time.sleep(2)
        proc.send_signal(signal.SIGTERM)
        sent = time.monotonic()
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert took < 5.0, f"SIGTERM answered after {took:.1f} s"
    assert "stopped by SIGTERM at env step 0, its checkpoint written" in err
    checkpoint = torch.load(RunDir(out).checkpoint, weights_only=True)
    assert checkpoint["step"] == 0 and checkpoint["eval_due"] is True
    assert checkpoint["llm_only"] is None, "the cut-short measurement is redone on resume"
