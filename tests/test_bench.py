"""``lgrl bench sample-efficiency``: method labels and bad input, the report from synthetic run
directories (no training), skip/resume/start with the trainer replaced, and one tiny real bench."""

from __future__ import annotations

import csv
import dataclasses
import json
import signal
from pathlib import Path

import pytest

from lgrl.bench import runner
from lgrl.bench.claim import claim
from lgrl.bench.layout import BenchDir
from lgrl.bench.report import write_report
from lgrl.bench.results import read_run
from lgrl.bench.spec import (
    NO_PLAN,
    BenchSpec,
    build_spec,
    check_recorded,
    parse_method,
    record_or_check,
    train_config,
)
from lgrl.cli.main import main
from lgrl.envs.registry import get_adapter
from lgrl.errors import InvalidOptionError
from lgrl.train.config import TrainConfig
from lgrl.train.methods import RLPD_UTD
from lgrl.train.rundir import RunDir, RunDirError
from lgrl.train.stopping import RunStopped

PICK, STACK = "PickCube-v1", "StackCube-v1"


# ---------------------------------------------------------------- labels, settings, bad input


@pytest.mark.parametrize(
    ("label", "method", "algo", "demos"),
    [
        ("lgrl-td3", "lgrl", "td3", None),
        ("td3-sparse", "sparse", "td3", None),
        ("td3-dense", "dense", "td3", None),
        ("text2reward-td3", "text2reward", "td3", None),
        ("sac-sparse", "sparse", "sac", None),
        ("sac-dense", "dense", "sac", None),
        ("lgrl-sac", "lgrl", "sac", None),
        ("lgrl-ppo", "lgrl", "ppo", None),
        ("rlpd-10", "rlpd", "sac", 10),
        ("rlpd-100", "rlpd", "sac", 100),
    ],
)
def test_labels_map_to_a_method_and_its_learner(
    label: str, method: str, algo: str, demos: int | None
) -> None:
    spec = parse_method(label)
    assert (spec.label, spec.method, spec.algo, spec.demos, spec.trained) == (
        label,
        method,
        algo,
        demos,
        True,
    )


def test_labels_are_normalised_and_llm_only_is_not_trained() -> None:
    assert parse_method("Sparse-TD3").label == "td3-sparse"
    assert parse_method("RLPD-10").label == "rlpd-10"
    assert not parse_method("llm-only").trained
    assert parse_method("rlpd-10").display == "RLPD (10 demos)"
    assert parse_method("lgrl-td3").display == "LGRL-TD3"


def one_line(err: pytest.ExceptionInfo[InvalidOptionError]) -> str:
    message = str(err.value)
    assert message and "\n" not in message
    return message


@pytest.mark.parametrize(
    ("label", "expected"),
    [
        ("oracle", "unknown method 'oracle'; valid: llm-only, lgrl-td3"),
        ("lgrl-adam", "unknown method 'lgrl-adam'"),
        ("rlpd-td3", "rlpd is named by its number of demonstrations, e.g. rlpd-10"),
        ("rlpd-0", "rlpd is named by its number of demonstrations"),
        ("rlpd", "rlpd is named by its number of demonstrations"),
    ],
)
def test_an_unknown_method_is_refused_with_what_is_valid(label: str, expected: str) -> None:
    with pytest.raises(InvalidOptionError) as err:
        parse_method(label)
    message = one_line(err)
    assert expected in message
    if "unknown" in expected:
        assert "td3-sparse" in message and "rlpd-N" in message


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        ({"tasks": ["NoSuchTask-v1"]}, "unknown task 'NoSuchTask-v1'"),
        ({"steps": 0}, "--steps must be >= 1, got 0"),
        ({"seeds": []}, "--seeds takes one or more seeds >= 0"),
        ({"seeds": [-1]}, "--seeds takes one or more seeds >= 0"),
        ({"plan_sets": ["gpt5"]}, "unknown plan set 'gpt5'"),
        ({"episode_steps": ["StackCube-v1=50"]}, "--episode-steps names 'StackCube-v1'"),
        ({"eval_every": 0}, "--eval-every must be >= 1"),
        ({"methods": ["llm-only"]}, "add a trained method"),
        ({"steps_per_task": ["PickCube-v1"]}, "--steps-per-task takes TASK=N"),
        ({"steps_per_task": ["PegInsertionSide-v1=5"]}, "which is not in --tasks"),
        ({"steps_per_task": ["PickCube-v1=0"]}, "--steps-per-task PickCube-v1 must be >= 1"),
        ({"rlpd_utd": 0.0}, "--utd must be a finite number > 0"),
        ({"rlpd_utd": float("nan")}, "--utd must be a finite number > 0"),
        (
            {"tasks": [PICK, STACK], "steps": None, "steps_per_task": ["PickCube-v1=5"]},
            "no step budget for StackCube-v1",
        ),
    ],
)
def test_bad_settings_are_one_line_errors(overrides: dict[str, object], expected: str) -> None:
    settings: dict[str, object] = {"tasks": [PICK], "methods": ["lgrl-td3"], "steps": 100}
    with pytest.raises(InvalidOptionError) as err:
        build_spec(**{**settings, **overrides})  # type: ignore[arg-type]
    assert expected in one_line(err)


def test_defaults_are_fig_3a_with_an_evaluation_every_tenth_of_a_task(tmp_path: Path) -> None:
    spec = build_spec(tasks=None, methods=None, steps=1000, steps_per_task=["StackCube-v1=3000"])
    assert spec.tasks == [PICK, STACK]
    assert spec.methods == [
        "llm-only",
        "lgrl-td3",
        "td3-sparse",
        "td3-dense",
        "text2reward-td3",
        "rlpd-10",
        "rlpd-100",
    ]
    assert spec.steps == {PICK: 1000, STACK: 3000}
    assert spec.eval_every == {PICK: 100, STACK: 300}
    assert (spec.eval_episodes, spec.final_eval_episodes, spec.seeds) == (20, 50, [0])
    assert spec.rlpd_utd == RLPD_UTD  # recorded as the number used, not as "the default"
    per_task_only = build_spec(
        tasks=None, methods=None, steps=None, steps_per_task=[f"{PICK}=30", f"{STACK}=50"]
    )
    assert per_task_only.steps == {PICK: 30, STACK: 50}


def test_each_run_trains_its_method_on_the_benchmark_schedule(tmp_path: Path) -> None:
    methods = ["lgrl-td3", "td3-dense", "rlpd-10"]
    spec = build_spec(tasks=[PICK], methods=methods, steps=500, rlpd_utd=8.0)
    lgrl = train_config(spec, PICK, parse_method("lgrl-td3"), seed=3)
    assert (lgrl.method, lgrl.algo, lgrl.seed, lgrl.total_steps) == ("lgrl", "td3", 3, 500)
    assert (lgrl.eval_every, lgrl.checkpoint_every, lgrl.video_episodes) == (50, 50, 0)
    assert lgrl.utd_ratio is None  # --utd is RLPD's
    dense = train_config(spec, PICK, parse_method("td3-dense"), seed=0)
    assert (dense.method, dense.algo) == ("dense", "td3")
    demos = tmp_path / "d.npz"
    rlpd = train_config(spec, PICK, parse_method("rlpd-10"), seed=0, demos=demos)
    assert (rlpd.method, rlpd.algo, rlpd.utd_ratio, rlpd.demos) == ("rlpd", "sac", 8.0, str(demos))
    assert rlpd.resolved().sac.utd_ratio == 8.0


def test_every_run_checkpoints_its_experience_so_a_resume_continues_with_its_data() -> None:
    labels = ["lgrl-td3", "lgrl-ppo", "sac-dense", "td3-sparse"]
    spec = build_spec(tasks=[PICK], methods=labels, steps=500)
    # A checkpoint falls mid-rollout for PPO too (every eval_every steps, not per rollout).
    assert all(train_config(spec, PICK, parse_method(m), seed=0).save_buffer for m in labels)


def test_a_refusal_names_only_the_learner_settings_that_differ(tmp_path: Path) -> None:
    bench = BenchDir(tmp_path / "b")
    record_or_check(bench, build_spec(tasks=[PICK], methods=["rlpd-10"], steps=100, rlpd_utd=4))
    with pytest.raises(InvalidOptionError) as refused:
        check_recorded(bench, build_spec(tasks=[PICK], methods=["rlpd-10"], steps=100, rlpd_utd=8))
    message = str(refused.value)
    assert "method_settings.rlpd-10.utd_ratio 4.0 there, 8.0 now" in message
    assert "rlpd_utd 4.0 there, 8.0 now" in message and "batch_size" not in message


def test_a_driver_waits_for_another_drivers_bench_json_instead_of_refusing_its_folder(
    tmp_path: Path,
) -> None:
    """Two drivers started together on one new folder: the second sees the first's half-written
    bench.json (a temporary file) under its lock, waits, and goes on with the settings."""
    import threading

    from lgrl.bench.claim import claim
    from lgrl.bench.spec import EXPERIMENT

    bench = BenchDir(tmp_path / "b")
    spec = build_spec(tasks=[PICK], methods=["lgrl-td3"], steps=100)
    errors: list[BaseException] = []

    def second_driver() -> None:
        try:
            record_or_check(bench, spec)
        except BaseException as err:  # noqa: BLE001  (the test reports it)
            errors.append(err)

    with claim(bench.settings):  # the first driver, part-way through writing bench.json
        (bench.root / ".bench.json.tmp").write_text("{")
        waiting = threading.Thread(target=second_driver)
        waiting.start()
        waiting.join(timeout=1.0)
        assert waiting.is_alive()  # waiting for the lock, not refusing the folder
        (bench.root / ".bench.json.tmp").unlink()
        record = {"experiment": EXPERIMENT, "settings": spec.to_dict()}
        bench.settings.write_text(json.dumps(record))
    waiting.join(timeout=30)
    assert not waiting.is_alive() and errors == []
    stranger = tmp_path / "mine"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("mine")
    with pytest.raises(InvalidOptionError, match="is not a benchmark folder"):
        record_or_check(BenchDir(stranger), spec)
    assert sorted(p.name for p in stranger.iterdir()) == ["notes.txt"]  # no lock file left in it


def test_other_settings_on_an_existing_benchmark_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bench = BenchDir(tmp_path / "b")
    spec = build_spec(tasks=[PICK], methods=["lgrl-td3"], steps=100)
    record_or_check(bench, spec)
    recorded = json.loads(bench.settings.read_text())
    assert recorded["experiment"] == "sample-efficiency"
    assert recorded["settings"]["steps"] == {PICK: 100}
    record_or_check(bench, spec)  # the same settings continue
    argv = ["bench", "sample-efficiency", "--tasks", PICK, "--methods", "lgrl-td3"]
    assert main([*argv, "--steps", "200", "--out", str(bench.root)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "holds a benchmark with other settings (steps" in err
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    assert main([*argv, "--steps", "100", "--out", str(tmp_path / "other")]) == 2
    assert "is not a benchmark folder" in capsys.readouterr().err
    assert main(["bench", "sample-efficiency", "--out", str(tmp_path / "none")]) == 2
    assert "holds no benchmark" in capsys.readouterr().err
    assert main([*argv, "--out", str(tmp_path / "x")]) == 2
    assert "no step budget for PickCube-v1: give --steps N" in capsys.readouterr().err
    zero = [*argv, "--steps", "100", "--learner-threads", "0", "--out", str(tmp_path / "y")]
    assert main(zero) == 2
    assert "--learner-threads: 0 is below 1; give 1 or more" in capsys.readouterr().err
    assert not (tmp_path / "y").exists()  # refused before anything was written


# ---------------------------------------------------------------- report from synthetic runs


def fake_run(
    path: Path,
    steps: list[int],
    success: list[float],
    llm_only: float,
    sps: float,
    finished: bool = True,
    episode_steps: int = 30,
) -> None:
    """What the trainer leaves in a run directory, without training."""
    run_dir = RunDir(path)
    if not run_dir.config.exists():
        run_dir.write_json(run_dir.config, {"episode_steps": episode_steps})
    rows = [
        {"step": s, "success_rate": v, "mean_return": 0.0, "sps": sps}
        for s, v in zip(steps, success, strict=True)
    ]
    run_dir.write_metrics(rows)
    if finished:
        result = {"success_rate": success[-1], "llm_only_success": llm_only, "steps": steps[-1]}
        run_dir.write_json(run_dir.result, {**result, "wall_s": steps[-1] / sps})


def table_rows(text: str, task: str) -> dict[str, list[str]]:
    """The method rows of ``task``'s table: label -> cells."""
    section = text.split(f"## {task}")[1].split("\n## ")[0]
    rows = [line for line in section.splitlines() if line.startswith("| ")]
    cells = [[c.strip() for c in row.strip("|").split("|")] for row in rows]
    return {row[0]: row[1:] for row in cells[1:]}


@pytest.fixture
def synthetic(tmp_path: Path) -> tuple[BenchSpec, BenchDir]:
    """Two methods on PickCube, seeds 0 and 1: LGRL finished both, the sparse baseline only seed 0
    (its seed 1 is still training with high, not-yet-final numbers); StackCube has no runs yet."""
    spec = build_spec(
        tasks=[PICK, STACK],
        methods=["llm-only", "lgrl-td3", "td3-sparse"],
        steps=100,
        seeds=[0, 1],
        eval_every=20,
    )
    bench = BenchDir(tmp_path / "bench")
    record_or_check(bench, spec)
    points = [0, 20, 40, 60, 80, 100]
    # Seed 0 alone crosses 0.8 at step 40, the mean over seeds only at 60.
    fake_run(
        bench.run(PICK, "reference", "lgrl-td3", 0), points, [0, 0.5, 0.9, 0.9, 1.0, 1.0], 0.6, 40.0
    )
    fake_run(
        bench.run(PICK, "reference", "lgrl-td3", 1), points, [0, 0.3, 0.3, 0.8, 0.8, 0.9], 0.4, 60.0
    )
    # The final evaluation one env step past the budget (2 envs, odd batch): it still counts.
    sparse = [0, 20, 40, 60, 80, 101]
    # A baseline uses no plan: one run per seed, whatever the plan sets; the LLM-only figure its
    # run measured (of the default plans) is not the panel's.
    fake_run(
        bench.run(PICK, NO_PLAN, "td3-sparse", 0),
        sparse,
        [0, 0, 0.1, 0.1, 0.2, 0.3],
        0.0,
        100.0,
    )
    fake_run(
        bench.run(PICK, NO_PLAN, "td3-sparse", 1),
        points[:3],
        [1, 1, 1],
        0.4,
        100.0,
        finished=False,
    )
    return spec, bench


def test_the_table_reads_budgets_threshold_llm_only_and_throughput(
    synthetic: tuple[BenchSpec, BenchDir],
) -> None:
    spec, bench = synthetic
    records = write_report(spec, bench)
    assert [(r.method, r.seed) for r in records] == [
        ("lgrl-td3", 0),
        ("lgrl-td3", 1),
        ("td3-sparse", 0),
    ]
    text = bench.table.read_text()
    header = next(line for line in text.splitlines() if line.startswith("| method"))
    assert (
        "| 25 | 50 | 75 | 100 | best | gain over LLM-only | steps to 0.2 | steps to 0.5 | "
        "steps to 0.8 |"
    ) in header
    pick = table_rows(text, PICK)
    # Budgets 25/50/75 read the evaluations at 20/40/60; means over the two seeds with their
    # 95 % t-intervals (t = 12.71 with one degree of freedom), clipped to [0, 1].
    assert pick["lgrl-td3"] == [
        "0,1",
        "0.40 [0.00, 1.00]",
        "0.60 [0.00, 1.00]",
        "0.85 [0.21, 1.00]",
        "0.95 [0.31, 1.00]",
        "0.95",
        # Per seed, the final success minus that run's LLM-only: 1.0 - 0.6 and 0.9 - 0.4.
        "+0.45 [-0.19, +1.00]",
        "20",
        "40",
        "60",
        "50",
    ]
    # Only the finished seed counts; its final evaluation one step past the budget too.
    assert pick["td3-sparse"] == [
        "0",
        "0.00",
        "0.10",
        "0.10",
        "0.30",
        "0.30",
        "—",  # a baseline uses no plan: no gain over the plan's LLM-only
        "80",
        "not reached",
        "not reached",
        "100",
    ]
    # LLM-only per seed (0.6 and 0.4) over the plan-using runs, then over seeds.
    assert pick["llm-only"] == ["—"] + ["0.50"] * 5 + ["—"] * 5
    assert f"## {PICK}, reference plans, 30-step episodes (100 env steps)" in text
    assert f"## {STACK}" not in text  # no finished run yet


def test_curves_hold_every_evaluation_of_the_finished_runs_and_the_figure_is_drawn(
    synthetic: tuple[BenchSpec, BenchDir],
) -> None:
    spec, bench = synthetic
    write_report(spec, bench)
    with bench.curves.open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["task", "plan_set", "method", "seed", "step", "success_rate"]
    assert len(rows) == 18  # 3 finished runs x 6 evaluations; the unfinished run is left out
    assert rows[9] == {
        "task": PICK,
        "plan_set": "reference",
        "method": "lgrl-td3",
        "seed": "1",
        "step": "60",
        "success_rate": "0.8",
    }
    assert bench.plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert bench.plot.stat().st_size > 20_000  # two panels with curves, bands and legends


def test_a_repeated_final_evaluation_counts_once(tmp_path: Path) -> None:
    """A run resumed from its final checkpoint evaluates its last step again."""
    path = tmp_path / "run"
    fake_run(path, [0, 50, 100, 100], [0.0, 0.5, 0.7, 0.9], 0.5, 10.0)
    record = read_run(PICK, "reference", "lgrl-td3", 0, RunDir(path))
    assert record is not None
    assert (record.steps, record.success) == ([0, 50, 100], [0.0, 0.5, 0.9])


def test_report_only_regenerates_from_the_run_directories(
    synthetic: tuple[BenchSpec, BenchDir], capsys: pytest.CaptureFixture[str]
) -> None:
    _, bench = synthetic
    assert main(["bench", "sample-efficiency", "--out", str(bench.root), "--report-only"]) == 0
    out = capsys.readouterr().out
    assert "| lgrl-td3 | 0,1 | 0.40 [0.00, 1.00] |" in out and "finished runs: 3" in out
    assert bench.curves.exists() and bench.table.exists() and bench.plot.exists()


# ---------------------------------------------------------------- skip, resume, start


def test_finished_runs_are_skipped_checkpointed_ones_resumed_and_the_rest_started(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    bench = BenchDir(tmp_path / "bench")
    argv = ["bench", "sample-efficiency", "--tasks", PICK, "--methods", "llm-only", "lgrl-td3"]
    argv += [
        "td3-sparse",
        "rlpd-10",
        "--steps",
        "100",
        "--seeds",
        "0",
        "1",
        "--out",
        str(bench.root),
        "--learner-threads",
        "2",
    ]
    spec = build_spec(
        tasks=[PICK],
        methods=["llm-only", "lgrl-td3", "td3-sparse", "rlpd-10"],
        steps=100,
        seeds=[0, 1],
    )
    record_or_check(bench, spec)
    # lgrl-td3 seed 0 finished; seed 1 was killed after a checkpoint (its config says 7 episodes,
    # which the resume must keep); the rest never started.
    fake_run(bench.run(PICK, "reference", "lgrl-td3", 0), [0, 100], [0.2, 0.9], 0.5, 30.0)
    killed = RunDir(bench.run(PICK, "reference", "lgrl-td3", 1))
    started = train_config(spec, PICK, parse_method("lgrl-td3"), 1)
    # Started before benchmark runs kept their replay buffer.
    old = {**started.to_dict(), "eval_episodes": 7, "save_buffer": False}
    killed.write_json(killed.config, old)
    killed.checkpoint.parent.mkdir(parents=True)
    killed.checkpoint.write_bytes(b"checkpoint")

    made: list[tuple[str, int, int]] = []

    def make_demos(task: str, n: int, path: Path, fits: int) -> Path:
        made.append((task, n, fits))
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"demos")
        return path

    calls: list[tuple[str, str, int, bool, int, str | None]] = []

    def train_run(config: TrainConfig, run_dir: RunDir, resume: bool) -> None:
        assert config.save_buffer  # a run started before buffers were kept keeps it from now on
        assert config.torch_threads == 2  # how it runs: taken from this invocation, resumes too
        calls.append(
            (
                run_dir.root.parent.name,
                config.method,
                config.seed,
                resume,
                config.eval_episodes,
                config.demos,
            )
        )
        fake_run(run_dir.root, [0, 100], [0.0, 0.5], 0.5, 30.0)

    monkeypatch.setattr(runner, "make_demos", make_demos)
    monkeypatch.setattr(runner, "train_run", train_run)
    assert main(argv) == 0
    demos = str(bench.demos(PICK, 10).resolve())
    assert made == [(PICK, 10, get_adapter(PICK).profile().episode_steps)]
    assert calls == [
        ("lgrl-td3", "lgrl", 1, True, 7, None),
        ("td3-sparse", "sparse", 0, False, 20, None),
        ("td3-sparse", "sparse", 1, False, 20, None),
        ("rlpd-10", "rlpd", 0, False, 20, demos),
        ("rlpd-10", "rlpd", 1, False, 20, demos),
    ]
    captured = capsys.readouterr()
    assert "run 1/6: PickCube-v1 reference plans lgrl-td3 seed 0 (finished, skipped)" in (
        captured.err
    )
    assert "run 2/6: PickCube-v1 reference plans lgrl-td3 seed 1 (resuming)" in captured.err
    assert "run 6/6: PickCube-v1 without a plan rlpd-10 seed 1 (starting)" in captured.err
    assert "6 runs: 1 already finished, 1 resumed, 4 started" in captured.out
    assert (
        "| rlpd-10 | 0,1 | 0.00 | 0.00 | 0.00 | 0.50 | 0.50 | — | 100 | 100 | not reached | 30 |"
        in (captured.out)
    )
    # Everything is finished now: the same command trains nothing and makes no demos.
    calls.clear()
    made.clear()
    assert main(argv) == 0
    assert (calls, made) == ([], [])
    assert "6 runs: 6 already finished, 0 resumed, 0 started" in capsys.readouterr().out


def test_a_run_claimed_by_another_process_is_left_to_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    bench = BenchDir(tmp_path / "bench")
    argv = ["bench", "sample-efficiency", "--tasks", PICK, "--methods", "lgrl-td3", "td3-sparse"]
    argv += ["--steps", "100", "--out", str(bench.root)]
    record_or_check(bench, build_spec(tasks=[PICK], methods=["lgrl-td3", "td3-sparse"], steps=100))
    trained: list[str] = []

    def train_run(config: TrainConfig, run_dir: RunDir, resume: bool) -> None:
        trained.append(run_dir.root.parent.name)
        fake_run(run_dir.root, [0, 100], [0.0, 0.5], 0.5, 30.0)

    monkeypatch.setattr(runner, "train_run", train_run)
    # A lock held on another open file is what a second benchmark process holds (flock locks
    # belong to the open file, not to the process).
    with claim(bench.run(PICK, "reference", "lgrl-td3", 0)) as held:
        assert held
        assert main(argv) == 0
    assert trained == ["td3-sparse"]
    captured = capsys.readouterr()
    skipped = "run 1/2: PickCube-v1 reference plans lgrl-td3 seed 0 (training in another process"
    assert skipped in captured.err
    assert "2 runs: 0 already finished, 0 resumed, 1 started, 1 left to other processes" in (
        captured.out
    )
    # Released (its process ended without finishing it): the next run of the command takes it.
    assert main(argv) == 0
    assert trained == ["td3-sparse", "lgrl-td3"]


def test_a_run_stopped_by_a_signal_says_to_run_the_bench_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Not ``--resume``: a benchmark resumes its unfinished runs itself."""
    bench = BenchDir(tmp_path / "bench")
    argv = ["bench", "sample-efficiency", "--tasks", PICK, "--methods", "lgrl-td3"]
    argv += ["--steps", "100", "--out", str(bench.root)]

    def train_run(config: TrainConfig, run_dir: RunDir, resume: bool) -> None:
        raise RunStopped(signal.SIGTERM, 42, run_dir.root)

    monkeypatch.setattr(runner, "train_run", train_run)
    assert main(argv) == 128 + signal.SIGTERM
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("lgrl bench sample-efficiency: error: stopped by SIGTERM at env step 42")
    assert last.endswith("run the same lgrl bench command again; it resumes this run from there")


# ---------------------------------------------------------------- one real tiny bench


@pytest.mark.sim
def test_a_tiny_real_bench_trains_and_reports(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bench"
    argv = ["bench", "sample-efficiency", "--tasks", PICK, "--methods", "llm-only", "lgrl-td3"]
    argv += ["td3-sparse", "--steps", "60", "--eval-every", "60", "--eval-episodes", "1"]
    argv += ["--final-eval-episodes", "1", "--seeds", "0", "--out", str(out)]
    assert main(argv) == 0
    bench = BenchDir(out)
    for plan_set, method in (("reference", "lgrl-td3"), (NO_PLAN, "td3-sparse")):
        result = json.loads((bench.run(PICK, plan_set, method, 0) / "result.json").read_text())
        assert result["steps"] == 60
    with bench.curves.open() as f:
        rows = [(r["method"], r["step"]) for r in csv.DictReader(f)]
    assert rows == [
        ("lgrl-td3", "0"),
        ("lgrl-td3", "60"),
        ("td3-sparse", "0"),
        ("td3-sparse", "60"),
    ]
    pick = table_rows(bench.table.read_text(), PICK)
    assert set(pick) == {"llm-only", "lgrl-td3", "td3-sparse"}
    assert pick["lgrl-td3"][0] == "0" and pick["llm-only"][1] in ("0.00", "1.00")
    assert bench.plot.stat().st_size > 0
    assert (
        "run 2/2: PickCube-v1 without a plan td3-sparse seed 0 (starting)"
        in capsys.readouterr().err
    )


def test_recorded_rows_rebuild_the_table_and_mark_older_code(
    synthetic: tuple[BenchSpec, BenchDir], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import subprocess

    spec, bench = synthetic
    rows = tmp_path / "fig3"
    write_report(spec, bench, rows)
    files = sorted(p.relative_to(rows).as_posix() for p in rows.rglob("*.json"))
    assert files == [
        "PickCube-v1/none/td3-sparse/s0.json",
        "PickCube-v1/reference/lgrl-td3/s0.json",
        "PickCube-v1/reference/lgrl-td3/s1.json",
    ]
    figure = tmp_path / "fig3.png"
    assert main(["bench", "report", str(rows), "--json", "--plot", str(figure)]) == 0
    from_rows = json.loads(capsys.readouterr().out)
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["bench", "report", str(bench.root), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == from_rows
    lgrl = next(r for r in from_rows if r["method"] == "lgrl-td3")
    assert lgrl["seeds"] == [0, 1] and lgrl["steps_to"] == {"0.2": 20, "0.5": 40, "0.8": 60}
    assert lgrl["best"] == pytest.approx(0.95) and lgrl["older_code"] == []
    # A row made by the repository's first commit is other library code: marked, not hidden.
    first = subprocess.run(
        ["git", "rev-list", "--max-parents=0", "HEAD"], capture_output=True, text=True, check=True
    ).stdout.split()[0]
    row = rows / "PickCube-v1/none/td3-sparse/s0.json"
    recorded = json.loads(row.read_text())
    row.write_text(json.dumps({**recorded, "commit": first}))
    assert main(["bench", "report", str(rows)]) == 0
    assert "| td3-sparse * (seeds 0) |" in capsys.readouterr().out
    # So is a run started by this code and resumed under other code.
    row.write_text(json.dumps({**recorded, "resume_commits": [first]}))
    assert main(["bench", "report", str(rows), "--json"]) == 0
    sparse = next(r for r in json.loads(capsys.readouterr().out) if r["method"] == "td3-sparse")
    assert sparse["older_code"] == [0] and first in sparse["commits"]
    assert len(sparse["commits"]) == 2


def test_a_row_names_every_commit_its_run_was_resumed_under() -> None:
    from lgrl.bench.results import resume_commits

    starts = [{"git_commit": "a"}, {"git_commit": "a"}, {"git_commit": "b"}, {"git_commit": "b"}]
    assert resume_commits(starts) == ["b"]
    assert resume_commits([{"git_commit": "a"}, {"git_commit": None}]) == []


def test_a_run_resumed_without_its_replay_buffer_is_recorded_and_marked(tmp_path: Path) -> None:
    from lgrl.bench.results import read_run, summary, table_markdown

    def run(name: str, algo: str, save_buffer: bool, starts: list[dict[str, object]]) -> RunDir:
        run_dir = RunDir(tmp_path / name)
        config = {"algo": algo, "save_buffer": save_buffer, "episode_steps": 30}
        run_dir.write_json(run_dir.config, config)
        run_dir.write_json(run_dir.provenance, starts)
        fake_run(run_dir.root, [0, 100], [0.0, 0.5], 0.5, 30.0)
        return run_dir

    legacy = {"git_commit": None}  # a record from before a start said whether it resumed
    start, kept, refilled = (
        {"resume": False},
        {"resume": True, "experience_restored": True},
        {"resume": True, "experience_restored": False},
    )
    cases = {
        "lost": ("td3", False, [legacy] * 3),
        "kept": ("sac", True, [legacy] * 2),
        "ppo": ("ppo", False, [legacy] * 2),
        "once": ("td3", False, [legacy]),
        "told": ("td3", True, [start, kept, refilled]),
        "started-over": ("sac", False, [start, start]),
    }
    records = {}
    for seed, (name, (algo, save, starts)) in enumerate(cases.items()):
        record = read_run(PICK, "reference", name, seed, run(name, algo, save, starts))
        assert record is not None
        records[name] = record
    counted = {n: (r.resumes, r.resumes_without_buffer) for n, r in records.items()}
    assert counted == {
        "lost": (2, 2),
        "kept": (1, 0),
        "ppo": (1, 0),
        "once": (0, 0),
        "told": (2, 1),
        "started-over": (0, 0),
    }
    rows = summary(list(records.values()))
    marked = {r["method"]: r["resumed_without_buffer"] for r in rows}
    assert marked == {n: [] for n in cases} | {"lost": [0], "told": [4]}
    table = table_rows(table_markdown(rows), PICK)
    assert "lost † (seeds 0)" in table and "kept" in table


def test_a_bench_json_from_before_plan_sets_and_seed_lists_still_reads() -> None:
    spec = build_spec(tasks=[PICK], methods=["lgrl-td3"], steps=100, seeds=[0, 1])
    old = spec.to_dict()
    for newer in ("plan_sets", "episode_steps", "method_settings", "backend"):
        old.pop(newer)
    old["seeds"] = 2  # a count, as it was recorded then
    read = BenchSpec.from_dict(old)
    assert read.seeds == [0, 1] and read.plan_sets == ["reference"] and read.backend == "cpu"
    with pytest.raises(InvalidOptionError, match="bench.json settings have keys"):
        BenchSpec.from_dict({**spec.to_dict(), "surprise": 1})


def test_a_baseline_runs_once_and_is_shown_beside_each_plan_set_at_its_own_length(
    tmp_path: Path,
) -> None:
    from lgrl.bench.report import spec_panels
    from lgrl.bench.results import collect, groups, summary

    spec = build_spec(
        tasks=[PICK],
        methods=["llm-only", "lgrl-td3", "td3-dense"],
        steps=100,
        plan_sets=["reference", "gpt4o"],
        episode_steps=[f"{PICK}=100"],
    )
    bench = BenchDir(tmp_path / "bench")
    planned = [(p, m.label) for _, p, m, _ in spec.runs()]
    assert planned == [("reference", "lgrl-td3"), ("gpt4o", "lgrl-td3"), (NO_PLAN, "td3-dense")]
    assert spec_panels(spec) == [(PICK, "reference", 100), (PICK, "gpt4o", 100)]
    fake_run(bench.run(PICK, "reference", "lgrl-td3", 0), [0, 100], [1.0, 1.0], 1.0, 9.0, True, 100)
    fake_run(bench.run(PICK, "gpt4o", "lgrl-td3", 0), [0, 100], [0.2, 0.8], 0.2, 9.0, True, 100)
    fake_run(bench.run(PICK, NO_PLAN, "td3-dense", 0), [0, 100], [0.0, 0.4], 0.7, 9.0, True, 100)
    records = collect(spec, bench)
    assert [r.episode_steps for r in records] == [100, 100, 100]
    # A row of the same task at another episode length joins no panel of these.
    short = dataclasses.replace(records[2], episode_steps=30)
    panels = groups([*records, short])
    assert list(panels) == [(PICK, "reference", 100), (PICK, "gpt4o", 100), (PICK, NO_PLAN, 30)]
    assert [list(m) for m in panels.values()] == [
        ["lgrl-td3", "td3-dense"],
        ["lgrl-td3", "td3-dense"],
        ["td3-dense"],
    ]
    rows = {(r["plan_set"], r["method"]): r for r in summary(records)}
    # Each panel's LLM-only is its own plan's; the baseline's own measurement counts nowhere.
    assert rows["reference", "td3-dense"]["llm_only"] == 1.0
    assert rows["gpt4o", "td3-dense"]["llm_only"] == pytest.approx(0.2)
    assert rows["gpt4o", "td3-dense"]["success"]["100"]["mean"] == pytest.approx(0.4)


def test_a_report_of_a_folder_with_no_finished_run_says_so_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from lgrl.cli.main import main

    (tmp_path / "rows").mkdir()
    assert main(["bench", "report", str(tmp_path / "rows")]) == 0
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "no finished runs" in err
    assert main(["bench", "report", str(tmp_path / "rows"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == []
    assert main(["bench", "report", str(tmp_path / "missing")]) == 2
    assert "neither a benchmark folder nor a folder of rows" in capsys.readouterr().err


COMMITTED_ROW = (
    Path(__file__).parents[1] / "benchmarks/results/fig3/PickCube-v1/gpt4o/lgrl-td3/s0.json"
)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda row: {**row, "llm_only": float("nan")}, "a success rate is nan"),
        (lambda row: {**row, "success": [7.5] * len(row["steps"])}, "a success rate is 7.5"),
        (lambda row: {**row, "success": "lots"}, "success is not a list as long as steps"),
        (lambda row: {**row, "success": row["success"][:-1]}, "not a list as long as steps"),
        (lambda row: {**row, "seed": "zero"}, "seed is 'zero', not a whole number"),
        (lambda row: {**row, "sps": float("inf")}, "sps is inf"),
        (lambda row: [row], "a row is a JSON object, not list"),
    ],
)
def test_a_damaged_row_is_one_line_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change, words: str
) -> None:
    """Rows are committed files a person may edit: an impossible one is refused, not drawn."""
    path = tmp_path / "rows" / "PickCube-v1" / "gpt4o" / "lgrl-td3" / "s0.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(change(json.loads(COMMITTED_ROW.read_text()))))
    assert main(["bench", "report", str(tmp_path / "rows")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and f"{path} is not a benchmark row" in err and words in err, err


def test_a_row_that_is_a_folder_or_binary_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "rows" / "PickCube-v1" / "gpt4o" / "lgrl-td3"
    (folder / "s0.json").mkdir(parents=True)
    assert main(["bench", "report", str(tmp_path / "rows")]) == 2
    assert "is not a benchmark row (Is a directory)" in capsys.readouterr().err
    (folder / "s0.json").rmdir()
    (folder / "s0.json").write_bytes(bytes(range(128, 256)))
    assert main(["bench", "report", str(tmp_path / "rows")]) == 2
    assert "is not a benchmark row" in capsys.readouterr().err


def test_a_finished_run_with_a_damaged_result_or_metrics_is_one_line(tmp_path: Path) -> None:
    run = RunDir(tmp_path / "run")
    run.root.mkdir()
    run.result.write_text("[]")
    run.metrics.write_text("step,success_rate\n0,0.0\n")
    with pytest.raises(RunDirError, match=r"run holds a damaged result \(AttributeError"):
        read_run(PICK, "gpt4o", "lgrl-td3", 0, run)
    run.result.write_text(json.dumps({"steps": 10, "llm_only_success": 0.5}))
    run.metrics.write_text("step,success_rate\nx,y\n")
    with pytest.raises(RunDirError, match=r"metrics.csv is corrupt \(could not convert"):
        read_run(PICK, "gpt4o", "lgrl-td3", 0, run)
    run.metrics.write_text("step,success_rate\n10,7.5\n")
    with pytest.raises(RunDirError, match=r"a success rate is 7.5, not a number in \[0, 1\]"):
        read_run(PICK, "gpt4o", "lgrl-td3", 0, run)
