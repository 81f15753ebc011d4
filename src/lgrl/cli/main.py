"""Entry point of the ``lgrl`` console script.

Each command lives in its own module exposing ``register(subparsers)``, which adds its parser and
sets ``func``. Errors derived from :class:`lgrl.errors.LgrlError` are printed as one line and exit
non-zero; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from lgrl.errors import LgrlError

COMMAND_MODULES = ("doctor", "tasks", "rollout", "plan", "train", "eval")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lgrl",
        description="LLM-guided reinforcement learning for robot manipulation on ManiSkill3.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"lgrl.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except LgrlError as err:
        print(f"lgrl {args.command}: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print(f"lgrl {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
