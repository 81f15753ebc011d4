"""Failures that end in one line with exit status 2 and leave nothing half-written: errors raised
by a user's task module, a benchmark row copied under another seed, files and LLM replies past
their size limit, plan files and runs whose message names the fix; and output into a closed
pipe, which ends quietly as Unix tools do."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import pytest
import torch

from cli_helpers import LGRL, run_lgrl
from lgrl.cli.main import main
from lgrl.demos.storage import DemoFileError, load_demos
from lgrl.llm.client import ChatRequest, OpenAIChatBackend
from lgrl.llm.errors import LLMResponseError
from lgrl.planning.store import PlanFileError, load_plan, shipped_plan_path
from lgrl.train.config import TrainConfig
from lgrl.train.rundir import RunDir, RunDirError
from llm_server import FakeLLMServer, Reply
from test_user_tasks import TASK_FILE, TASK_ID, isolated_tasks  # noqa: F401  (a fixture)


def zero_steps_task(folder: Path, tag: str) -> tuple[Path, str]:
    """A task file whose profile asks for episodes of no step, and its task id (one of its
    own: ManiSkill warns when an env id is registered twice)."""
    task_id = f"LgrlTestZeroSteps{tag.title()}-v1"
    text = TASK_FILE.replace(TASK_ID, task_id).replace("profile_with(25,", "profile_with(0,")
    return written(folder, "zero_steps.py", text), task_id


FRAMES_ID = "LgrlTestBrokenFrames-v1"
#: A task whose adapter's frames() fails the third time it is called (a primitive's start).
BROKEN_FRAMES = TASK_FILE.replace(TASK_ID, FRAMES_ID).replace(
    "    def profile(self):",
    "    calls = 0\n\n"
    "    def frames(self, state):\n"
    "        type(self).calls += 1\n"
    "        if type(self).calls == 3:\n"
    "            raise RuntimeError('frame three is broken')\n"
    "        return super().frames(state)\n\n"
    "    def profile(self):",
)

READ_ID = "LgrlTestBrokenRead-v1"
#: A task whose adapter fails reading the simulator's state the third time, in a worker process.
BROKEN_READ = TASK_FILE.replace(TASK_ID, READ_ID).replace(
    '        return {"goal_pos": env.goal_site.pose.p}',
    "        type(self).reads = getattr(type(self), 'reads', 0) + 1\n"
    "        if type(self).reads == 3:\n"
    "            raise RuntimeError('state three is broken')\n"
    '        return {"goal_pos": env.goal_site.pose.p}',
)


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    return lines[0]


def written(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# ------------------------------------------------------------------ 4: user code
@pytest.mark.usefixtures("isolated_tasks")
@pytest.mark.parametrize("command", ["tasks", "eval", "train"])
def test_a_profile_with_episodes_of_no_step_is_one_line_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    task, task_id = zero_steps_task(tmp_path, command)
    argv = {
        "tasks": ["tasks"],
        "eval": ["eval", task_id, "--policy", "base", "--episodes", "1"],
        "train": ["train", task_id, "--steps", "20", "--out", str(tmp_path / "run")],
    }[command]
    assert main([*argv, "--task-module", str(task)]) == 2
    line = error_line(capsys)
    assert f"{task}, line " in line and "in RaiseCubeAdapter.profile: ValueError: " in line
    assert "episode_steps must be >= 1, got 0" in line and "LGRL_DEBUG=1" in line, line
    assert not (tmp_path / "run").exists()


@pytest.mark.usefixtures("isolated_tasks")
@pytest.mark.parametrize("how", ["variable", "option"])
def test_debug_shows_the_traceback_of_a_user_code_error(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    how: str,
) -> None:
    task, _ = zero_steps_task(tmp_path, f"debug{how}")
    if how == "variable":
        monkeypatch.setenv("LGRL_DEBUG", "1")
    debug = ["--debug"] if how == "option" else []
    assert main(["tasks", *debug, "--task-module", str(task)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):")
    assert f'File "{task}", line ' in err and "profile_with(0," in err
    assert err.strip().splitlines()[-1].startswith("lgrl tasks: error: ")


def test_an_error_of_lgrl_itself_keeps_its_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    import lgrl.cli.tasks

    def broken(args: object) -> int:
        raise KeyError("a bug of lgrl's own")

    monkeypatch.setattr(lgrl.cli.tasks, "run", broken)
    with pytest.raises(KeyError):
        main(["tasks"])


@pytest.mark.sim
def test_frames_failing_mid_evaluation_is_one_line(tmp_path: Path) -> None:
    task = written(tmp_path, "broken_frames.py", BROKEN_FRAMES)
    argv = ["eval", FRAMES_ID, "--task-module", str(task), "--policy", "base", "--episodes", "3"]
    proc = run_lgrl(*argv)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip() and "WARN" not in line]
    assert len(lines) == 1 and "in RaiseCubeAdapter.frames: RuntimeError: frame three" in lines[0]


@pytest.mark.sim
def test_a_task_failing_in_a_worker_process_is_one_line(tmp_path: Path) -> None:
    task = written(tmp_path, "broken_read.py", BROKEN_READ)
    proc = run_lgrl("rollout", READ_ID, "--task-module", str(task), "--num-envs", "2")
    assert proc.returncode == 2, proc.stderr
    for word in ("Traceback", "ERROR", "WARN"):  # nor gymnasium's lines about the workers
        assert word not in proc.stderr, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]  # after the progress bar's
    assert last.startswith(f"lgrl rollout: error: {task}, line ")
    assert "in RaiseCubeAdapter.read_extra: RuntimeError: state three is broken" in last


@pytest.mark.sim
def test_frames_failing_mid_training_leaves_a_resumable_run(tmp_path: Path) -> None:
    task = written(tmp_path, "broken_frames.py", BROKEN_FRAMES)
    out = tmp_path / "run"
    args = [
        "--task-module", str(task), "--num-envs", "1", "--steps", "2", "--eval-episodes", "3",
        "--final-eval-episodes", "1", "--video-episodes", "0", "--out", str(out),
    ]  # fmt: skip
    proc = run_lgrl("train", FRAMES_ID, *args)
    assert proc.returncode == 2, proc.stderr
    assert "in RaiseCubeAdapter.frames: RuntimeError: frame three is broken" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert torch.load(RunDir(out).checkpoint, weights_only=True)["step"] == 0
    # The user fixes the file; the run goes on from its checkpoint.
    task.write_text(TASK_FILE.replace(TASK_ID, FRAMES_ID), encoding="utf-8")
    resumed = run_lgrl("train", FRAMES_ID, "--resume", "--out", str(out), "--json")
    assert resumed.returncode == 0, resumed.stderr
    assert "from its checkpoint at step 0" in resumed.stderr
    assert json.loads(resumed.stdout.strip().splitlines()[-1])["steps"] == 2


# ------------------------------------------------------------------ 5: a copied row
def test_a_row_copied_under_another_seed_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    committed = Path(__file__).parents[1] / "benchmarks/results/fig3/PickCube-v1/gpt4o/lgrl-td3"
    rows = tmp_path / "rows"
    folder = rows / "PickCube-v1" / "gpt4o" / "lgrl-td3"
    folder.mkdir(parents=True)
    for source in sorted(committed.glob("s*.json")):
        (folder / source.name).write_text(source.read_text())
    (folder / "s9.json").write_text((committed / "s0.json").read_text())  # cp s0.json s9.json
    assert main(["bench", "report", str(rows)]) == 2
    line = error_line(capsys)
    assert f"{folder / 's0.json'} and {folder / 's9.json'} are rows of one run" in line, line
    assert "seed 0" in line and "remove the one that is a copy" in line


# ------------------------------------------------------------------ 6: a closed pipe
@pytest.mark.parametrize("command", [["tasks"], ["reward", "show", "PickCube-v1"]])
def test_output_into_a_closed_pipe_ends_quietly(command: list[str]) -> None:
    proc = subprocess.Popen(
        [str(LGRL), *command], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # the reader goes before anything is written, as `| head -1` does
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 141, err
    assert err == "", err


# ------------------------------------------------------------------ 7: size limits
def test_a_huge_file_named_as_a_row_is_refused_unread(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    row = tmp_path / "rows" / "PickCube-v1" / "reference" / "lgrl-td3" / "s0.json"
    row.parent.mkdir(parents=True)
    with row.open("wb") as f:
        f.truncate(1_000_000_000)  # 1 GB (sparse: no disk used)
    started = time.monotonic()
    assert main(["bench", "report", str(tmp_path / "rows")]) == 2
    assert time.monotonic() - started < 10
    line = error_line(capsys)
    assert f"{row} is not a benchmark row ({row} is longer than 64,000,000 characters)" in line


def test_run_files_past_their_limit_or_not_text_are_one_line(tmp_path: Path) -> None:
    run = RunDir(tmp_path)
    with run.result.open("wb") as f:
        f.truncate(1_000_000_000)
    with pytest.raises(RunDirError, match="result.json is no file a run writes .* longer than"):
        run.read_json(run.result)
    run.metrics.write_bytes(b"step,success_rate\n\xff\xfe\n")
    with pytest.raises(RunDirError, match="metrics.csv is no file a run writes .not UTF-8 text"):
        run.read_metrics()


def test_a_huge_demo_file_is_refused_unread(tmp_path: Path) -> None:
    demos = tmp_path / "demos.npz"
    with demos.open("wb") as f:
        f.truncate(2_000_000_000)  # 2 GB (sparse), past any demo file
    with pytest.raises(DemoFileError, match="is not a demo file .* is larger than"):
        load_demos(demos)


#: The size of the reply that took a gigabyte of memory to parse.
FIFTY_MB = 50_000_000


def _huge_reply_without_length() -> Reply:
    body = json.dumps({"choices": [{"message": {"content": "x" * FIFTY_MB}}]}).encode()
    head = b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nConnection: close\r\n\r\n"
    return Reply(raw=head + body)  # read until the server closes: bounded as it comes


@pytest.mark.parametrize(
    ("reply", "words"),
    [
        ("x" * FIFTY_MB, r"sent a reply of [\d,]+ bytes \(at most"),
        (_huge_reply_without_length(), r"sent a reply of more than [\d,]+ bytes"),
        (
            Reply(content="{}", headers={"Content-Encoding": "gzip"}),
            r"sent a gzip-compressed reply, though asked for none, .* answers uncompressed",
        ),
    ],
    ids=["declared-length", "no-length", "compressed"],
)
def test_an_llm_reply_past_its_limit_is_refused_before_it_is_parsed(
    reply: str | Reply, words: str
) -> None:
    with FakeLLMServer([reply]) as server:
        backend = OpenAIChatBackend(api_key="test", base_url=server.base_url)
        request = ChatRequest.build("fake-model", [{"role": "user", "content": "plan"}])
        with pytest.raises(LLMResponseError, match=words):
            backend.complete(request)
        assert server.count == 1, "refused at once, not retried"


def test_an_llm_reply_within_its_limit_is_read_as_before() -> None:
    with FakeLLMServer(["fine"]) as server:
        backend = OpenAIChatBackend(api_key="test", base_url=server.base_url)
        request = ChatRequest.build("fake-model", [{"role": "user", "content": "plan"}])
        assert backend.complete(request) == "fine"
    headers = {k.lower(): v for k, v in server.requests[0].headers.items()}
    assert headers["accept-encoding"] == "identity"  # so bytes read are bytes parsed


# ------------------------------------------------------------------ 8: smaller ones
def test_duplicate_keys_in_a_plan_file_are_refused(tmp_path: Path) -> None:
    text = shipped_plan_path("PickCube-v1").read_text()
    twice = text.replace('"format": 1,', '"format": 1,\n  "format": 1,', 1)
    assert twice != text
    with pytest.raises(PlanFileError, match="ambiguous: the key 'format' appears twice"):
        load_plan(written(tmp_path, "plan.json", twice))


@pytest.mark.parametrize(
    ("data", "fix"),
    [
        (b"\xef\xbb\xbf{}", "save it as UTF-8 without one, e.g. `sed -i"),
        ('{"instruction": "Pick the cube \u00e9"}'.encode("latin-1"), "save it as UTF-8, e.g."),
    ],
    ids=["byte-order-mark", "latin-1"],
)
def test_a_plan_file_in_another_encoding_names_the_fix(
    tmp_path: Path, data: bytes, fix: str
) -> None:
    path = tmp_path / "plan.json"
    path.write_bytes(data)
    with pytest.raises(PlanFileError, match="plan file .*") as refused:
        load_plan(path)
    assert fix in str(refused.value) and "\n" not in str(refused.value)


@pytest.mark.usefixtures("isolated_tasks")
def test_a_run_whose_task_module_moved_names_the_way_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    task_id = "LgrlTestMovedCube-v1"
    moved = written(tmp_path, "new_place.py", TASK_FILE.replace(TASK_ID, task_id))
    run = RunDir(tmp_path / "run")
    config = TrainConfig(task=task_id, task_modules=[str(tmp_path / "old_place.py")])
    run.root.mkdir()
    run.config.write_text(json.dumps(config.to_dict()))
    assert main(["eval", task_id, "--policy", str(run.root)]) == 2
    line = error_line(capsys)
    assert f"was trained with the task module {tmp_path / 'old_place.py'}, which is gone" in line
    assert "give its new place with --task-module FILE" in line
    # Given its new place, the run is found (and here fails for want of a checkpoint).
    assert main(["eval", task_id, "--task-module", str(moved), "--policy", str(run.root)]) == 2
    assert "has no checkpoint" in error_line(capsys)


@pytest.mark.sim
def test_steps_that_are_no_multiple_of_the_envs_say_how_they_round(tmp_path: Path) -> None:
    proc = run_lgrl(
        "train", "PickCube-v1", "--steps", "1", "--num-envs", "2", "--eval-episodes", "1",
        "--final-eval-episodes", "1", "--video-episodes", "0", "--json", "--out",
        str(tmp_path / "run"),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "the run trains 2 env steps, not 1: give a multiple of --num-envs" in proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1])["steps"] == 2


def test_a_huge_bench_json_is_refused_unread(tmp_path: Path) -> None:
    import os

    from lgrl.bench.layout import BenchDir
    from lgrl.bench.spec import load_recorded
    from lgrl.errors import InvalidOptionError

    bench = BenchDir(tmp_path)
    with open(bench.settings, "wb") as file:  # sparse: 300 MB that take no disk
        file.truncate(300_000_000)
    assert os.path.getsize(bench.settings) == 300_000_000
    with pytest.raises(InvalidOptionError, match="corrupt"):
        load_recorded(bench)
