"""The help of every ``lgrl`` command: one line of help per option, each default shown, a short
``lgrl train --help``, and a dry run that shows only the learner that runs."""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator

import pytest

from lgrl.cli._args import HelpFormatter, shows_default
from lgrl.cli.main import METHOD_NAMES, build_parser, main


def every_parser(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    """``parser`` and each of its commands and sub-commands."""
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for command in action.choices.values():
                yield from every_parser(command)


def options(parser: argparse.ArgumentParser) -> Iterator[argparse.Action]:
    for action in parser._actions:
        if action.option_strings and not isinstance(action, argparse._HelpAction):
            yield action


PARSERS = {p.prog: p for p in every_parser(build_parser())}


def help_text(command: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main([*command, "--help"]) == 0
    return capsys.readouterr().out


def test_every_command_and_sub_command_is_walked() -> None:
    assert {"lgrl train", "lgrl eval", "lgrl bench sample-efficiency", "lgrl reward check"} <= set(
        PARSERS
    )


@pytest.mark.parametrize("prog", sorted(PARSERS))
def test_every_option_has_a_help_line(prog: str) -> None:
    parser = PARSERS[prog]
    assert parser.formatter_class is HelpFormatter
    for action in options(parser):
        assert action.help and action.help.strip(), f"{prog} {action.option_strings[0]}"


@pytest.mark.parametrize("prog", sorted(PARSERS))
def test_every_default_is_shown(prog: str) -> None:
    parser = PARSERS[prog]
    formatter = parser._get_formatter()
    for action in options(parser):
        if shows_default(action):
            shown = formatter._expand_help(action)
            assert "default" in shown, f"{prog} {action.option_strings[0]}: {shown}"


def test_a_default_is_added_once() -> None:
    parser = argparse.ArgumentParser(formatter_class=HelpFormatter)
    parser.add_argument("--n", type=int, default=3, help="count")
    parser.add_argument("--m", type=int, default=4, help="count (default: 4)")
    parser.add_argument("--seed", type=int, default=0, help="seed")
    parser.add_argument("--flag", action="store_true", help="a switch")
    text = parser.format_help()
    assert "--n N" in text and "count (default: 3)" in text
    assert text.count("(default: 4)") == 1
    assert "seed (default: 0)" in text and "a switch (default" not in text


def test_train_help_is_short(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "80")
    text = help_text(["train"], capsys)
    assert len(text.splitlines()) <= 80
    assert text.startswith("usage: lgrl train TASK [options]\n")
    for group in ("learner:", "LGRL (--method lgrl):", "baselines:", "ExploRLLM ("):
        assert f"\n{group}" in text


@pytest.mark.parametrize(
    "command", [["train"], ["bench"], ["bench", "sample-efficiency"], ["bench", "plan-errors"]]
)
def test_train_and_bench_name_the_same_methods(
    command: list[str], capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "1000")  # the mapping on one line
    assert METHOD_NAMES in help_text(command, capsys).splitlines()


@pytest.mark.parametrize("algo", ["td3", "ppo", "sac"])
def test_a_dry_run_shows_only_the_learner_that_runs(
    algo: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["train", "PickCube-v1", "--dry-run", "--algo", algo]) == 0
    sections = {line.split(".")[0] for line in capsys.readouterr().out.splitlines() if "." in line}
    assert algo in sections and not sections & ({"td3", "ppo", "sac"} - {algo})
    assert main(["train", "PickCube-v1", "--dry-run", "--algo", algo, "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert algo in printed and not printed.keys() & ({"td3", "ppo", "sac"} - {algo})
