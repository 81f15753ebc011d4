"""lgrl from Python: ``lgrl.train``, ``lgrl.evaluate`` and ``lgrl.plan``.

Each runs the command of the same name in this process, so its options, defaults, checks and
results are the command line's: a keyword argument is the command's option with underscores for
dashes (``steps=50_000`` for ``--steps 50000``, ``plan_set="gpt4o"``, ``num_envs=1``), ``True``
turns a flag on (``save_buffer=True``; ``False`` turns an on/off option off), a list repeats an
option (``alternative=["0:1"]``, ``task_module=["my_task.py"]``), and ``None`` leaves the
command's default. ``lgrl train --help`` lists them all. A bad option or value raises
:class:`lgrl.errors.LgrlError` with the command's one-line message; nothing is printed but the
training's progress (on stderr).

CPU runs with several envs (``train``'s default is 2) start worker processes with forkserver,
which import the main script again: in a script, keep the calls behind
``if __name__ == "__main__":``; ``num_envs=1`` runs in this process.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
from typing import TYPE_CHECKING, Any

from lgrl.errors import InvalidOptionError

if TYPE_CHECKING:
    from lgrl.planning.plan import Plan
    from lgrl.train.trainer import TrainResult


def train(task: str, **options: Any) -> TrainResult:
    """``lgrl train TASK`` with ``options``: the finished run's result (its folder in
    ``run_dir``, ``success_rate``, ``llm_only_success``, ``steps``, ``episodes``, ``wall_s``,
    ``plot``). ``out=`` names the run folder (default ``runs/TASK-ALGO-sSEED``)."""
    from lgrl.train.trainer import TrainResult

    if options.get("dry_run"):
        raise InvalidOptionError("lgrl.train: dry_run prints a config; use the command line")
    if options.get("method") == "explorllm":
        raise InvalidOptionError(
            "lgrl.train runs LGRL and the baselines; train ExploRLLM with `lgrl train TASK "
            "--method explorllm` (its result is the run's result.json)"
        )
    data = json.loads(_run("train", task, options).strip().splitlines()[-1])
    return TrainResult(**data)


def evaluate(task: str, policy: str = "base", **options: Any) -> dict[str, Any]:
    """``lgrl eval TASK --policy POLICY --json`` with ``options``: its summary (``episodes``,
    ``success_rate``, ``mean_return``, ``mean_length``, ``stalled``, ``unreachable``, and per
    chosen alternative where the plan has several). ``policy`` is ``base`` (LLM-only), a run
    folder, or the tabletop's ``code``/``cap``."""
    summary: dict[str, Any] = json.loads(
        _run("eval", task, {"policy": policy, **options}).strip().splitlines()[-1]
    )
    return summary


def plan(task: str, **options: Any) -> Plan:
    """``lgrl plan TASK`` with ``options`` (``plan_set=``, or ``llm="openai", base_url=...,
    model=...``): the plan, validated against the task's scene."""
    from lgrl.planning.store import validate_plan

    return validate_plan(json.loads(_run("plan", task, options)), f"lgrl plan {task}")


def _run(command: str, task: str, options: dict[str, Any]) -> str:
    """Run ``lgrl COMMAND TASK --json`` with ``options`` in this process; its standard output."""
    from lgrl.cli.main import build_parser, command_start

    started = command_start()
    parser = build_parser()
    argv = [command, task, *_flags(_actions(parser, command), command, options), "--json"]
    complaint = io.StringIO()
    try:
        with contextlib.redirect_stderr(complaint):
            args = parser.parse_args(argv)
    except SystemExit:  # argparse's usage error, already one line
        message = complaint.getvalue().strip().splitlines()
        raise InvalidOptionError(
            message[-1] if message else f"lgrl {command}: bad options"
        ) from None
    args.started = started
    if args.task_module and not getattr(args, "loads_task_modules", False):
        from lgrl.envs.registry import load_task_module

        for source in args.task_module:
            load_task_module(source)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        args.func(args)
    return out.getvalue()


def _actions(parser: argparse.ArgumentParser, command: str) -> dict[str, argparse.Action]:
    """The options of ``command``'s parser by their long name."""
    for action in parser._actions:  # argparse keeps its sub-parsers here, and nowhere public
        if isinstance(action, argparse._SubParsersAction):
            sub = action.choices[command]
            return {s: a for a in sub._actions for s in a.option_strings if s.startswith("--")}
    raise AssertionError("the lgrl parser has no commands")


def _flags(actions: dict[str, argparse.Action], command: str, options: dict[str, Any]) -> list[str]:
    """``options`` as the command line's arguments."""
    argv: list[str] = []
    for key, value in options.items():
        flag = "--" + key.replace("_", "-")
        action = actions.get(flag)
        if action is None or key in ("json", "help"):
            raise InvalidOptionError(f"lgrl {command} has no option {flag} (from {key}=)")
        if value is None:
            continue
        if isinstance(value, bool):
            if value:
                argv.append(flag)
            elif isinstance(action, argparse.BooleanOptionalAction):
                argv.append("--no-" + flag[2:])
            continue
        if isinstance(value, list | tuple):
            if action.nargs in ("+", "*"):
                argv += [flag, *map(str, value)]
            else:
                for item in value:
                    argv += [flag, str(item)]
            continue
        argv += [flag, str(value)]
    return argv
