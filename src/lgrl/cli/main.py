"""Entry point of the ``lgrl`` console script.

Each command lives in its own module of this package exposing ``register(subparsers, common)``,
which adds its parser (with the ``common`` options every command takes) and sets ``func``; a new
command is a new module, found here by listing the package. Command modules import
nothing heavy at module level, so ``--help`` answers at once. Errors derived from
:class:`lgrl.errors.LgrlError` are printed as one line and exit non-zero, and so are exceptions
raised in a user's task module (:mod:`lgrl.usercode`); anything else is a bug and keeps its
traceback. Output into a pipe whose reader has gone ends quietly, as Unix tools do.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
import time
from pathlib import Path
from typing import NoReturn

from lgrl.cli._args import HelpFormatter
from lgrl.errors import LgrlError, UnknownTaskError

#: When the console script's process imported this module (``time.monotonic()``).
_IMPORTED = time.monotonic()
_first_call = True


def command_start() -> float:
    """When the running command started: a deadline the user gives it (``lgrl plan
    --deadline``) counts from here. The first command of a process started when the process
    imported the CLI (start-up included); a later one, in-process, when it was called."""
    global _first_call
    first, _first_call = _first_call, False
    return _IMPORTED if first else time.monotonic()


#: How a ``lgrl bench`` method label names a ``lgrl train`` run, under both commands' ``--help``.
METHOD_NAMES = (
    "bench methods: lgrl-td3 is --method lgrl --algo td3, td3-sparse is --method sparse --algo "
    "td3, rlpd-10 is --method rlpd (10 demos)"
)

#: The order ``--help`` lists commands in; commands not named here follow alphabetically.
HELP_ORDER = ("doctor", "tasks", "rollout", "plan", "train", "eval")


def command_modules() -> list[str]:
    """Names of the command modules in this package (every module but this one)."""
    here = [Path(__file__).parent.as_posix()]
    names = [m.name for m in pkgutil.iter_modules(here) if m.name != "main" and m.name[0] != "_"]
    rank = {name: i for i, name in enumerate(HELP_ORDER)}
    return sorted(names, key=lambda name: (rank.get(name, len(rank)), name))


def common_options() -> argparse.ArgumentParser:
    """Options every command takes: where user tasks come from."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--task-module",
        action="append",
        default=[],
        metavar="FILE",
        help="task file or module; repeatable (default: none)",
    )
    common.add_argument(
        "--debug",
        action="store_true",
        help="print an error's traceback (also: LGRL_DEBUG=1)",
    )
    return common


def subcommand_task_module_option(p: argparse.ArgumentParser) -> None:
    """``--task-module`` on a command's sub-command too (``lgrl reward check T --task-module F``).

    Its own option rather than the shared one, with no default: a sub-command's defaults overwrite
    what was parsed before it, which would drop ``lgrl reward --task-module F check T``'s value.
    """
    p.add_argument(
        "--task-module",
        action="append",
        default=argparse.SUPPRESS,
        metavar="FILE",
        help="a Python file (or module) defining a task; repeatable",
    )


class OneLineErrors(argparse.ArgumentParser):
    """A parser whose usage errors are one line, like every other error of the CLI: the message
    and where the usage is, not the whole usage block first (sub-command parsers inherit it)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrors(
        prog="lgrl",
        description="LLM-guided reinforcement learning for robot manipulation on ManiSkill3.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    common = common_options()
    for name in command_modules():
        importlib.import_module(f"lgrl.cli.{name}").register(sub, common)
    _name_each_command(parser)
    return parser


def _name_each_command(parser: argparse.ArgumentParser) -> None:
    """Give every (sub-)command its full name (``lgrl reward generate``) as ``args.prog``, so a
    run-time error is prefixed exactly as argparse prefixes that command's usage errors, and the
    help layout every command shares (:class:`lgrl.cli._args.HelpFormatter`)."""
    parser.formatter_class = HelpFormatter
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for command in action.choices.values():
                command.set_defaults(prog=command.prog)
                _name_each_command(command)


def unknown_task_message(err: UnknownTaskError, loaded_task_modules: bool) -> str:
    """What to do about a task this command does not know: the letters-and-bowls tasks are
    ExploRLLM's, run by ``train``/``eval`` only; a task defined in a file needs its module."""
    from lgrl.explorllm.tasks import TABLETOP_TASKS

    if err.task_id in TABLETOP_TASKS:
        return (
            f"{err.task_id} is an ExploRLLM tabletop task: it runs with `lgrl train "
            f"{err.task_id} --method explorllm` and `lgrl eval {err.task_id}` only"
        )
    hint = "" if loaded_task_modules else " (a task defined in a file needs --task-module FILE)"
    return f"{err}{hint}"


def main(argv: list[str] | None = None) -> int:
    started = command_start()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # --help, or a usage error already printed in one line
        return stop.code if isinstance(stop.code, int) else 2
    args.started = started
    try:
        if args.task_module and not getattr(args, "loads_task_modules", False):
            from lgrl.envs.registry import load_task_module

            for source in args.task_module:
                load_task_module(source)
        status = int(args.func(args) or 0)
        sys.stdout.flush()  # here, where a reader that went away is answered (not at exit)
        return status
    except BrokenPipeError:
        if not _stdout_closed():
            raise
        return _quiet_after_closed_stdout()
    except LgrlError as err:
        return _one_line(args, err)
    except KeyboardInterrupt:
        print(f"{args.prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as err:
        from lgrl.usercode import user_code_error

        found = user_code_error(err)
        if found is None:  # lgrl's own fault, or a library's: the traceback is the report
            raise
        return _one_line(args, found)


def _one_line(args: argparse.Namespace, err: LgrlError) -> int:
    """Print ``err`` as the command's one error line (after its traceback when debugging)."""
    from lgrl.usercode import debugging

    if getattr(args, "debug", False) or debugging():
        import traceback

        traceback.print_exception(getattr(err, "error", err), file=sys.stderr)
    message = str(err)
    if isinstance(err, UnknownTaskError):
        message = unknown_task_message(err, bool(args.task_module))
    print(f"{args.prog}: error: {message}", file=sys.stderr)
    return err.exit_code


#: What a shell reports for a Unix tool ended by writing into a closed pipe (128 + SIGPIPE).
CLOSED_PIPE_STATUS = 141


def _stdout_closed() -> bool:
    """Whether standard output is a pipe whose reader has gone (``lgrl tasks | head -1``); a
    broken pipe elsewhere (a socket) is no reason to end quietly."""
    import select

    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(events & select.POLLERR for _, events in poller.poll(0))
    except (OSError, ValueError, AttributeError):  # no file descriptor (a test's capture)
        return False


def _quiet_after_closed_stdout() -> int:
    """End as a Unix tool does when its reader has gone: no message, nothing more written.
    Standard output is pointed at /dev/null, so the interpreter's final flush of what is still
    buffered fails no more."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    return CLOSED_PIPE_STATUS


if __name__ == "__main__":
    sys.exit(main())
