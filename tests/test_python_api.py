"""``lgrl.train``, ``lgrl.evaluate`` and ``lgrl.plan`` are the commands of the same names, run in
this process: the same option names, defaults and checks, and the same results."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

import lgrl
from cli_helpers import run_lgrl
from lgrl.api import _run
from lgrl.errors import InvalidOptionError
from lgrl.planning.store import load_plan

#: A training short enough for a test: no learning yet (TD3 starts at 10k), but the whole loop.
SHORT = {
    "steps": 200,
    "eval_every": 100,
    "eval_episodes": 1,
    "final_eval_episodes": 1,
    "checkpoint_every": 200,
    "video_episodes": 0,
    "num_envs": 1,
    "seed": 3,
}


def as_flags(options: dict[str, object]) -> list[str]:
    return [a for k, v in options.items() for a in (f"--{k.replace('_', '-')}", str(v))]


def test_a_dry_run_resolves_the_same_config_as_the_command_line() -> None:
    options = {"method": "dense", "algo": "sac", "steps": 1000, "gamma": 0.9, "utd": 2}
    mine = json.loads(_run("train", "PickCube-v1", {**options, "dry_run": True}))
    cli = run_lgrl("train", "PickCube-v1", *as_flags(options), "--dry-run", "--json")
    assert cli.returncode == 0, cli.stderr[-2000:]
    assert mine == json.loads(cli.stdout)


def test_defaults_are_the_command_lines() -> None:
    mine = json.loads(_run("train", "PickCube-v1", {"dry_run": True}))
    cli = run_lgrl("train", "PickCube-v1", "--dry-run", "--json")
    assert mine == json.loads(cli.stdout)


def test_plan_is_the_shipped_plan_of_the_plan_set() -> None:
    plan = lgrl.plan("StackCube-v1", plan_set="gpt4o")
    assert plan == load_plan(Path(lgrl.__file__).parent / "planning/plans/gpt4o/StackCube-v1.json")


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"episodez": 2}, "lgrl eval has no option --episodez"),
        ({"episodes": 0}, "--episodes: 0 is below 1"),
    ],
)
def test_a_bad_option_raises_the_commands_one_line(options: dict[str, int], message: str) -> None:
    with pytest.raises(InvalidOptionError, match=message):
        lgrl.evaluate("PickCube-v1", **options)


def test_train_refuses_what_it_cannot_return() -> None:
    with pytest.raises(InvalidOptionError, match="--method explorllm"):
        lgrl.train("PlaceLetterInBowl-v1", method="explorllm")


@pytest.mark.sim
def test_evaluate_gives_the_command_lines_summary() -> None:
    mine = lgrl.evaluate("PickCube-v1", policy="base", episodes=2, seed=5)
    cli = run_lgrl("eval", "PickCube-v1", "--policy", "base", "--episodes", "2", "--seed", "5",
                   "--json")  # fmt: skip
    assert mine == json.loads(cli.stdout.strip().splitlines()[-1])


def metrics(run: Path) -> list[dict[str, str]]:
    with (run / "metrics.csv").open(encoding="utf-8") as f:
        return [{k: v for k, v in row.items() if k != "sps"} for row in csv.DictReader(f)]


@pytest.mark.sim
def test_train_gives_the_same_run_as_the_command_line(tmp_path: Path) -> None:
    """One env in this process, seeded: the run's evaluations are the CLI's, row for row."""
    script = (
        "import lgrl\n"
        f"result = lgrl.train('PickCube-v1', out={str(tmp_path / 'api')!r}, **{SHORT!r})\n"
        "print(result.run_dir, result.steps, result.success_rate)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.split()[1] == "200"
    cli = run_lgrl("train", "PickCube-v1", *as_flags(SHORT), "--out", str(tmp_path / "cli"))
    assert cli.returncode == 0, cli.stderr[-3000:]
    assert metrics(tmp_path / "api") == metrics(tmp_path / "cli")
