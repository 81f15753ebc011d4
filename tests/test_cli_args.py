"""Bad numbers, paths and option combinations are refused where the CLI reads them: one line
naming the option, exit 2, nothing trained or written (``lgrl.cli._args``)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from cli_helpers import run_lgrl
from lgrl.cli.main import main
from lgrl.errors import InvalidOptionError
from lgrl.train.bounds import LEAST_COUNTS
from lgrl.train.config import TrainConfig
from lgrl.train.trainer import validate


def command_of(argv: list[str]) -> str:
    """The command's full name as its errors name it (``reward generate``, ``bench report``)."""
    return " ".join(argv[:2]) if argv[0] in ("reward", "bench") else argv[0]


def one_line(capsys: pytest.CaptureFixture[str], command: str) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"lgrl {command}: error:") and "\n" not in err, err
    return err


@pytest.mark.parametrize("value", ["-1", str(2**32), "1.5"])
@pytest.mark.parametrize(
    "argv",
    [
        ["train", "PickCube-v1", "--dry-run", "--seed"],
        ["eval", "PickCube-v1", "--policy", "base", "--seed"],
        ["rollout", "PickCube-v1", "--seed"],
        ["demos", "PickCube-v1", "--n", "1", "--seed"],
        ["reward", "check", "PickCube-v1", "--seed"],
        ["bench", "sample-efficiency", "--out", "unused", "--seeds"],
    ],
)
def test_a_seed_outside_numpys_range_is_refused_by_every_command(
    argv: list[str], value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*argv, value]) == 2
    message = one_line(capsys, command_of(argv))
    assert "--seed" in message and value in message


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["train", "PickCube-v1", "--dry-run", "--episode-steps", "0"], "--episode-steps"),
        (["eval", "PickCube-v1", "--policy", "base", "--episode-steps", "-5"], "--episode-steps"),
        (["train", "PickCube-v1", "--dry-run", "--learning-starts", "-5"], "--learning-starts"),
        (["train", "PickCube-v1", "--dry-run", "--video-episodes", "-1"], "--video-episodes"),
        (["train", "PickCube-v1", "--dry-run", "--final-eval-episodes", "0"], "--final-eval"),
        (["doctor", "--steps", "0"], "--steps"),
        (["plan", "PickCube-v1", "--llm", "openai", "--max-retries", "21"], "--max-retries"),
    ],
)
def test_numbers_out_of_range_are_refused_before_any_work(
    argv: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    message = one_line(capsys, argv[0])
    assert flag in message and "give" in message


@pytest.mark.parametrize("field", sorted(LEAST_COUNTS))
def test_the_cli_and_the_library_refuse_the_same_counts(
    field: str, capsys: pytest.CaptureFixture[str]
) -> None:
    least = LEAST_COUNTS[field]
    option = "--steps" if field == "total_steps" else "--" + field.replace("_", "-")
    assert main(["train", "PickCube-v1", "--dry-run", option, str(least - 1)]) == 2
    assert f"{option}: {least - 1} is below {least}" in one_line(capsys, "train")
    assert main(["train", "PickCube-v1", "--dry-run", option, str(least)]) == 0
    capsys.readouterr()
    validate(dataclasses.replace(TrainConfig(), **{field: least}))
    with pytest.raises(InvalidOptionError, match=f"must be >= {least}, got {least - 1}"):
        validate(dataclasses.replace(TrainConfig(), **{field: least - 1}))


@pytest.mark.parametrize(
    ("instruction", "words"),
    [("a" * 301, "is 301 characters long; a plan's instruction holds at most 300"),
     ("pick\nlgrl plan: ok", "contains the control character '\\n'")],
)  # fmt: skip
def test_an_instruction_no_plan_could_hold_is_refused_before_any_llm_call(
    instruction: str, words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["plan", "PickCube-v1", "--llm", "openai", "--base-url", "http://127.0.0.1:9/v1"]
    assert main([*argv, "--instruction", instruction]) == 2
    assert words in one_line(capsys, "plan")


def test_a_model_name_with_a_newline_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    """It would break out of the header line of a generated reward or code file."""
    assert main(["reward", "generate", "PickCube-v1", "--llm", "openai", "--model", "m\nx"]) == 2
    assert "--model: 'm\\nx' contains a control character" in one_line(capsys, "reward generate")


def test_the_sandbox_child_prints_nothing_around_the_one_line_error(tmp_path: Path) -> None:
    """numpy, out of memory, imports its exception module; the sandbox refuses that import and
    the child would print the refusal's traceback to the terminal."""
    reward = tmp_path / "arange.py"
    reward.write_text(
        "import numpy as np\n\n\ndef compute_dense_reward(env, action):\n"
        "    return np.arange(10**12).sum() * np.ones(action.shape[0])\n"
    )
    proc = run_lgrl("reward", "check", "PickCube-v1", str(reward))
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "lgrl reward check: error: reward code exceeded its memory limit of 1024 MB (line 5: MemoryError)"
    ], proc.stderr


def test_reward_and_plan_files_are_read_no_further_than_their_limit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A device such as /dev/zero never ends; a file that long is refused at its limit."""
    huge = tmp_path / "huge.py"
    huge.write_text("#" * 100_001)
    assert main(["reward", "check", "PickCube-v1", str(huge)]) == 2
    assert "is longer than 100000 characters, the limit for reward code" in one_line(
        capsys, "reward check"
    )
    assert main(["plan", "PickCube-v1", "--plan", "/dev/zero"]) == 2
    assert "plan file /dev/zero is longer than 1000000 characters" in one_line(capsys, "plan")


def test_a_usage_error_is_one_line_that_points_to_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", "PickCube-v1"]) == 2
    message = one_line(capsys, "eval")
    assert "--policy" in message and "see lgrl eval --help" in message


def test_output_paths_of_the_wrong_kind_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a_file = tmp_path / "a_file.json"
    a_file.write_text("{}")
    cases = [
        (["train", "PickCube-v1", "--dry-run", "--out", str(a_file)], "is a file; give a folder"),
        (["demos", "PickCube-v1", "--n", "1", "--out", str(tmp_path)], "is a folder"),
        (["eval", "PickCube-v1", "--policy", "base", "--per-episode", str(tmp_path)], "folder"),
        (["eval", "PickCube-v1", "--policy", "base", "--video", str(a_file)], "is a file"),
        (["bench", "report", str(tmp_path), "--plot", str(tmp_path)], "is a folder"),
        (["bench", "sample-efficiency", "--out", str(a_file / "x")], "is a file"),
    ]
    for argv, expected in cases:
        assert main(argv) == 2, argv
        command = " ".join(argv[:2]) if argv[0] == "bench" else argv[0]
        assert expected in one_line(capsys, command), argv
    assert a_file.read_text() == "{}"


def test_an_existing_output_is_replaced_only_with_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    made = {name: tmp_path / name for name in ("demos.npz", "reward.py", "plan.json")}
    for path in made.values():
        path.write_text("made earlier")
    for argv in (
        ["demos", "PickCube-v1", "--n", "1", "--out", str(made["demos.npz"])],
        ["reward", "generate", "PickCube-v1", "--out", str(made["reward.py"])],
        ["plan", "PickCube-v1", "--out", str(made["plan.json"])],
    ):
        assert main(argv) == 2, argv
        assert "exists; give another --out, or --overwrite" in one_line(capsys, command_of(argv))
    assert all(path.read_text() == "made earlier" for path in made.values())
    assert main(["plan", "PickCube-v1", "--out", str(made["plan.json"]), "--overwrite"]) == 0
    assert json.loads(made["plan.json"].read_text())["task"] == "PickCube-v1"


def test_a_file_the_method_would_not_read_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "PickCube-v1", "--dry-run", "--demos", "demos.npz"]) == 2
    assert "--method lgrl does not read --demos (it goes with --method rlpd)" in one_line(
        capsys, "train"
    )
    argv = ["train", "PickCube-v1", "--dry-run", "--method", "rlpd", "--reward-file", "r.py"]
    assert main(argv) == 2
    assert "it goes with --method text2reward" in one_line(capsys, "train")


@pytest.mark.parametrize("option", [["--utd", "2"], ["--learning-starts", "100"]])
def test_an_off_policy_option_is_refused_for_ppo(
    option: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["train", "PickCube-v1", "--algo", "ppo", "--dry-run", *option]) == 2
    message = one_line(capsys, "train")
    assert option[0] in message and "choose --algo td3 or sac" in message


def test_explorllm_dry_run_prints_its_config_and_trains_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = ["train", "PlaceLetterInBowl-v1", "--method", "explorllm", "--out", str(out)]
    assert main([*argv, "--dry-run", "--json", "--epsilon", "0.5", "--steps", "30000"]) == 0
    config = json.loads(capsys.readouterr().out)
    assert config["epsilon"] == 0.5 and config["steps"] + config["warmup_steps"] == 30000
    assert not out.exists()
    assert main([*argv, "--dry-run", "--algo", "td3"]) == 2
    assert "--algo goes with the LGRL tasks" in one_line(capsys, "train")
    assert main([*argv, "--dry-run", "--candidate-episodes", "0"]) == 2
    assert "--candidate-episodes" in one_line(capsys, "train")
    assert main([*argv, "--dry-run", "--deadline", "5"]) == 2  # the shipped code: no LLM
    assert "--deadline goes with --llm openai or local" in one_line(capsys, "train")
    assert main(["train", "PickCube-v1", "--dry-run", "--deadline", "5"]) == 2
    assert "--deadline goes with --method explorllm" in one_line(capsys, "train")
    assert not out.exists()


def test_a_resume_refuses_an_option_that_would_change_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = ["train", "PickCube-v1", "--out", str(out)]
    assert main([*argv, "--dry-run", "--json", "--num-envs", "1", "--seed", "3"]) == 0
    out.mkdir()
    (out / "config.json").write_text(capsys.readouterr().out)
    for change, flag in (
        (["--plan-set", "gpt4o"], "--plan-set"),
        (["--method", "sparse"], "--method"),
        (["--num-envs", "4"], "--num-envs"),
        (["--learning-starts", "7"], "--learning-starts"),
    ):
        assert main([*argv, "--resume", *change]) == 2
        message = one_line(capsys, "train")
        assert f"trained with {flag}" in message and f"drop {' '.join(change)}" in message
    # The run's own values, given again or left out, are no change: the resume goes on (and here
    # stops at the missing checkpoint).
    assert main([*argv, "--resume", "--num-envs", "1", "--steps", "500"]) == 2
    assert "nothing to resume" in one_line(capsys, "train")


@pytest.mark.parametrize("argv", [["plan"], ["rollout"]])
def test_a_tabletop_task_outside_train_and_eval_says_where_it_runs(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([argv[0], "PlaceLetterInBowl-v1", *argv[1:]]) == 2
    message = one_line(capsys, argv[0])
    assert "ExploRLLM tabletop task" in message and "--method explorllm" in message


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--tasks", "TakeUmbrellaOutOfUmbrellaStand-v1", "--plan-sets", "gpt4o"], "no plan for"),
        (["--tasks", "OpenDrawer-v1", "--methods", "rlpd-10"], "no ManiSkill motion-planning"),
    ],
)
def test_a_benchmark_whose_runs_cannot_start_is_refused_before_it_is_recorded(
    tmp_path: Path, argv: list[str], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bench"
    assert main(["bench", "sample-efficiency", "--out", str(out), "--steps", "5", *argv]) == 2
    assert expected in one_line(capsys, "bench sample-efficiency")
    assert not out.exists()


def test_a_dry_run_reads_the_files_the_run_would_train_from(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A dry run that printed a config for a run that then fails at its first file would say
    the run is fine when it is not."""
    bad_plan = tmp_path / "plan.json"
    bad_plan.write_text("{")
    dry = ["train", "PickCube-v1", "--dry-run"]
    cases = [
        (["--plan", str(bad_plan)], "is not JSON"),
        (["--method", "rlpd"], "needs --demos FILE"),
        (["--method", "rlpd", "--demos", str(tmp_path / "none.npz")], "no demo file at"),
        (["--method", "text2reward", "--reward-file", str(tmp_path / "r.py")], "does not exist"),
    ]
    for extra, expected in cases:
        assert main([*dry, *extra]) == 2, extra
        assert expected in one_line(capsys, "train"), extra
    assert main([*dry, "--method", "text2reward", "--json"]) == 0  # the shipped reward


def test_a_report_on_a_training_run_points_to_eval(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "config.json").write_text("{}")
    assert main(["bench", "report", str(tmp_path)]) == 2
    assert "is a training run" in one_line(capsys, "bench report")


def test_eval_names_a_run_of_another_kind(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tabletop, pick = tmp_path / "explorllm", tmp_path / "pick"
    for run, config in ((tabletop, {"task": "PlaceLetterInBowl-v1", "method": "explorllm"}),
                        (pick, {"task": "PickCube-v1", "method": "rlpd", "algo": "sac"})):  # fmt: skip
        run.mkdir()
        (run / "config.json").write_text(json.dumps(config))
    assert main(["eval", "PickCube-v1", "--policy", str(tabletop)]) == 2
    assert "is an ExploRLLM run of PlaceLetterInBowl-v1" in one_line(capsys, "eval")
    assert main(["eval", "PlaceLetterInBowl-v1", "--policy", str(pick)]) == 2
    assert "is a PickCube-v1 run, not PlaceLetterInBowl-v1" in one_line(capsys, "eval")


@pytest.mark.parametrize("option", [["--deadline", "5"], ["--schema", "off"], ["--refresh"]])
def test_llm_options_without_an_llm_are_refused(
    option: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["plan", "PickCube-v1", *option]) == 2
    assert "goes with --llm openai or local" in one_line(capsys, "plan")
    if option[0] != "--schema":  # the options every command that asks an LLM has
        assert main(["reward", "generate", "PickCube-v1", *option]) == 2
        assert "goes with --llm openai or local" in one_line(capsys, "reward generate")


def test_an_output_named_for_another_format_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["demos", "PickCube-v1", "--n", "1", "--out", str(tmp_path / "d.json")]) == 2
    assert "does not end in .npz" in one_line(capsys, "demos")
    assert main(["bench", "report", str(tmp_path), "--plot", str(tmp_path / "fig.txt")]) == 2
    assert "does not end in .png" in one_line(capsys, "bench report")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    "argv",
    [
        ["demos", "PickCube-v1", "--n", "1", "--out", "/proc/d.npz"],  # before any demo is made
        ["train", "PickCube-v1", "--out", "/proc/lgrl/run", "--dry-run"],
    ],
)
def test_an_output_where_nothing_can_be_written_is_refused_before_any_work(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    """Tried by writing, not by permissions: root may write anywhere by those, yet not in /proc."""
    assert main(argv) == 2
    message = one_line(capsys, argv[0])
    assert "/proc cannot be written into" in message and "give a path you can write to" in message


def test_a_bench_json_that_cannot_be_read_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "bench.json").mkdir()
    assert main(["bench", "report", str(tmp_path)]) == 2
    assert "bench.json is corrupt (IsADirectoryError)" in one_line(capsys, "bench report")


def _hand_made_run(root: Path, **changes: object) -> Path:
    """A run folder with a config.json (``changes`` applied) and a result.json at 300 steps."""
    root.mkdir()
    config = {**TrainConfig(task="PickCube-v1", total_steps=300).to_dict(), **changes}
    (root / "config.json").write_text(json.dumps(config))
    (root / "result.json").write_text(json.dumps({"steps": 300, "llm_only_success": 0.5}))
    return root


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"episode_steps": -5}, "episode-steps must be >= 1, got -5"),
        ({"num_envs": 0}, "num-envs must be >= 1, got 0"),
        ({"method": "magic"}, "magic"),
        ({"seed": "zero"}, "WrongTypeError"),
    ],
)
def test_a_run_config_no_run_could_train_is_refused_by_eval_and_resume_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: dict[str, object], words: str
) -> None:
    """A hand-edited config.json: one line naming the file, not a silently wrong evaluation
    (a negative episode length evaluated to success 0.00) or a traceback."""
    run = _hand_made_run(tmp_path / "run", **change)
    assert main(["eval", "PickCube-v1", "--policy", str(run)]) == 2
    message = one_line(capsys, "eval")
    assert f"{run / 'config.json'} is not a valid run config" in message and words in message
    assert main(["train", "PickCube-v1", "--resume", "--out", str(run), "--steps", "600"]) == 2
    assert f"{run / 'config.json'} is not a valid run config" in one_line(capsys, "train")


def test_a_finished_run_is_not_resumed_unless_its_budget_grows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _hand_made_run(tmp_path / "run")
    before = sorted(p.name for p in run.iterdir())
    for steps in ([], ["--steps", "200"], ["--steps", "300"]):
        assert main(["train", "PickCube-v1", "--resume", "--out", str(run), *steps]) == 2
        assert "finished at env step 300; give --steps above 300" in one_line(capsys, "train")
    assert sorted(p.name for p in run.iterdir()) == before  # nothing written
