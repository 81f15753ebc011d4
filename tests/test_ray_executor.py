"""``lgrl bench sample-efficiency --executor ray`` (issue 22): the same rows as the local executor,
a killed trial resumed from its checkpoint, two drivers that never train a run twice, and
one-line errors for a cluster or storage that cannot be used."""

from __future__ import annotations

import csv
import json
import os
import re
import secrets
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import pytest

from cli_helpers import error_lines, run_lgrl
from lgrl.bench.layout import BenchDir
from lgrl.llm.server import free_port

pytestmark = pytest.mark.sim
PICK, STACK = "PickCube-v1", "StackCube-v1"
RAY = Path(sys.executable).with_name("ray")


@pytest.fixture(scope="module")
def head(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A Ray cluster of this machine, 2 CPUs, on 127.0.0.1, as `ray start --head` makes one.
    Ray (2.61) authenticates every client with a token: this process's environment carries it
    to the drivers the tests start."""
    port = free_port()
    temp = tmp_path_factory.mktemp("ray")
    os.environ["RAY_AUTH_TOKEN"] = secrets.token_hex(16)
    env = {**os.environ, "RAY_TMPDIR": str(temp)}
    subprocess.run(
        [str(RAY), "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port),
         "--num-cpus", "2", "--num-gpus", "0", "--include-dashboard", "false", "--disable-usage-stats"],
        check=True, capture_output=True, env=env, timeout=120,
    )  # fmt: skip
    try:
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([str(RAY), "stop", "--force"], capture_output=True, env=env, timeout=120)
        os.environ.pop("RAY_AUTH_TOKEN", None)


def tiny(out: Path, *extra: str, tasks: tuple[str, ...] = (PICK, STACK)) -> list[str]:
    return [
        "bench", "sample-efficiency", "--tasks", *tasks, "--methods", "llm-only", "lgrl-td3",
        "--steps", "60", "--eval-every", "30", "--eval-episodes", "1",
        "--final-eval-episodes", "2", "--seeds", "0", "--num-envs", "1", "--out", str(out),
        *extra,
    ]  # fmt: skip


def curves(out: Path) -> list[dict[str, str]]:
    with BenchDir(out).curves.open() as f:
        return list(csv.DictReader(f))


def llm_only(out: Path, task: str) -> float:
    run = BenchDir(out).run(task, "reference", "lgrl-td3", 0)
    result: float = json.loads((run / "result.json").read_text())["llm_only_success"]
    return result


def test_ray_rows_equal_the_local_executors(head: str, tmp_path: Path) -> None:
    local, on_ray = tmp_path / "local", tmp_path / "ray"
    assert run_lgrl(*tiny(local), timeout=900).returncode == 0
    proc = run_lgrl(
        *tiny(on_ray, "--executor", "ray", "--address", head, "--storage", str(tmp_path / "st")),
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    assert "2 runs: 0 already finished, 0 resumed, 2 started" in proc.stdout
    for task in (PICK, STACK):
        # LLM-only is the base policy on fixed episodes: the same wherever it runs.
        assert llm_only(on_ray, task) == llm_only(local, task)
    # Training repeats from a seed on CPU with one env (one simulator, seeded torch): the
    # curves are the same too.
    assert curves(on_ray) == curves(local)


class Driver(subprocess.Popen[str]):
    """``lgrl ARGV`` writing to ``sink``, killed if the test leaves its ``with`` early."""

    def __init__(self, argv: list[str], sink: IO[str]):
        lgrl = str(Path(sys.executable).with_name("lgrl"))
        super().__init__([lgrl, *argv], stdout=sink, stderr=subprocess.STDOUT, text=True)

    def __exit__(self, *exc: object) -> None:
        if self.poll() is None:
            self.kill()
        super().__exit__(*exc)  # type: ignore[arg-type]


def lock_holder(lock: Path) -> int:
    """The process holding ``lock`` (the run's claim, an flock), from ``/proc/locks``: the trial
    itself, found without guessing Ray's process titles (its agents' titles start with ``ray::``
    too, and the raylet does not outlive them)."""
    inode = lock.stat().st_ino
    for line in Path("/proc/locks").read_text().splitlines():
        fields = line.split()
        if fields[1] == "FLOCK" and int(fields[5].rsplit(":", 1)[1]) == inode:
            return int(fields[4])
    raise AssertionError(f"nobody holds {lock}")


def test_a_killed_trial_resumes_from_its_checkpoint_and_is_recorded_once(
    head: str, tmp_path: Path
) -> None:
    out, rows = tmp_path / "bench", tmp_path / "rows"
    argv = tiny(out, "--executor", "ray", "--address", head, "--record", str(rows), tasks=(PICK,))
    argv[argv.index("--steps") + 1] = "600"
    argv[argv.index("--eval-every") + 1] = "100"
    log = tmp_path / "driver.log"
    with log.open("w") as sink, Driver(argv, sink) as driver:
        run = BenchDir(out).run(PICK, "reference", "lgrl-td3", 0)
        deadline = time.monotonic() + 600
        while not (run / "checkpoints" / "last.pt").exists() and time.monotonic() < deadline:
            assert driver.poll() is None, log.read_text()[-2000:]
            time.sleep(0.5)
        assert (run / "checkpoints" / "last.pt").exists(), log.read_text()[-2000:]
        os.kill(lock_holder(run.with_name(run.name + ".lock")), signal.SIGKILL)
        assert driver.wait(timeout=900) == 0, log.read_text()[-2000:]
    said = log.read_text()
    assert "its process or node died; starting it again from its checkpoint" in said
    assert "Traceback" not in said and "Configuration for experiment" not in said, said[-2000:]
    steps = [int(r["step"]) for r in curves(out) if r["method"] == "lgrl-td3"]
    assert steps == sorted(set(steps)) and steps[-1] == 600, "resumed, no evaluation twice"
    starts = json.loads((run / "provenance.json").read_text())
    assert len(starts) == 2, "started once, resumed once after the kill"
    recorded = sorted(p.relative_to(rows).as_posix() for p in rows.rglob("*.json"))
    assert recorded == [f"{PICK}/reference/lgrl-td3/s0.json"]


def test_two_drivers_on_one_spec_train_each_run_once(head: str, tmp_path: Path) -> None:
    out, storage = tmp_path / "bench", tmp_path / "storage"
    argv = tiny(out, "--executor", "ray", "--address", head, "--storage", str(storage))
    lgrl = str(Path(sys.executable).with_name("lgrl"))
    drivers = [
        subprocess.Popen([lgrl, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outputs = [d.communicate(timeout=900) for d in drivers]
    assert [d.returncode for d in drivers] == [0, 0], [e for _, e in outputs]
    started = sum(int(re.search(r"(\d+) started", o)[1]) for o, _ in outputs)  # type: ignore[index]
    assert started == 2, outputs
    for task in (PICK, STACK):
        steps = [int(r["step"]) for r in curves(out) if r["task"] == task]
        assert steps == sorted(set(steps))


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--address", "127.0.0.1:{port}"], "no Ray head answers there"),
        (["--storage", "/proc/lgrl-cannot-write"], "cannot write there"),
        (["--backend", "gpu"], "the Ray cluster has none"),
    ],
)
def test_bad_cluster_input_is_one_line_and_writes_nothing(
    head: str, tmp_path: Path, extra: list[str], words: str
) -> None:
    extra = [e.format(port=free_port()) for e in extra]
    if "--address" not in extra:
        extra += ["--address", head]
    out = tmp_path / "bench"
    proc = run_lgrl(*tiny(out, "--executor", "ray", *extra), timeout=300)
    assert proc.returncode == 2
    (line,) = error_lines(proc)
    assert words in line and "Traceback" not in proc.stderr
    assert not out.exists()


def test_ray_options_without_the_ray_executor_are_refused(tmp_path: Path) -> None:
    proc = run_lgrl(*tiny(tmp_path / "bench", "--address", "127.0.0.1:6379"))
    assert proc.returncode == 2 and "--address needs --executor ray" in error_lines(proc)[0]


def test_the_local_path_imports_no_ray() -> None:
    code = "import lgrl.bench.runner, lgrl.cli.bench, sys; print('ray' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_the_explorllm_table_trains_its_rows_on_ray(head: str, tmp_path: Path) -> None:
    # Issue 22, item 2: the table script on the same executors; a tiny Table II (SH-NO, four
    # epsilons), every row trained as a Ray trial and read back into the table.
    runs = tmp_path / "runs"
    script = Path(__file__).parents[1] / "benchmarks" / "explorllm_table.py"
    smoke = ["--scale", "0.001", "--eval-every", "50000", "--eval-episodes", "1"]
    proc = subprocess.run(
        [sys.executable, str(script), "--table", "2", "--runs", str(runs), *smoke,
         "--candidate-episodes", "1", "--retrain", "--executor", "ray", "--address", head],
        capture_output=True, text=True, timeout=1200,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = sorted(p.parent.name for p in runs.glob("*/result.json"))
    assert rows == [f"SH-NO-eps{e}-s0" for e in ("0", "0.2", "0.5", "0.9")]
    assert all(json.loads((runs / r / "result.json").read_text())["commit"] for r in rows)
    assert (
        proc.stdout.count("| ExploRLLM (epsilon") == 3
        and "| plain SAC (epsilon 0) |" in proc.stdout
    )


def test_the_ray_executor_without_ray_installed_is_one_line(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from lgrl.bench.executors import RayExecutor
    from lgrl.errors import InvalidOptionError

    monkeypatch.setitem(sys.modules, "ray.tune", None)  # as if the extra were not installed
    with pytest.raises(InvalidOptionError, match=r"--executor ray needs Ray Tune.*\.\[ray\]"):
        RayExecutor().check(gpus_needed=False)
