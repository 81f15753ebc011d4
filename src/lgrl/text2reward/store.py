"""Reward files: the shipped reference rewards, and loading or saving any other one.

A reward file is plain Python in the Text2Reward format (``compute_dense_reward(env, action)``).
Loading only reads its text: the code is never imported, it runs only in the sandbox.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

from lgrl.fileio import TextTooLongError, atomic_write_text, read_text_at_most
from lgrl.sandbox.static_check import MAX_SOURCE_CHARS
from lgrl.text2reward.errors import RewardFileError


@dataclass(frozen=True)
class RewardCode:
    """The text of a reward function and where it came from (a path, for messages)."""

    task: str
    source: str
    origin: str


def shipped_rewards_dir() -> Path:
    return Path(str(files("lgrl.text2reward") / "rewards"))


def shipped_reward_path(task: str) -> Path:
    return shipped_rewards_dir() / f"{task}.py"


def shipped_tasks() -> list[str]:
    """Tasks with a shipped reference reward, sorted."""
    return sorted(p.stem for p in shipped_rewards_dir().glob("*.py"))


def load_reward(task: str, path: str | os.PathLike[str] | None = None) -> RewardCode:
    """The reward for ``task``: the file at ``path``, else the shipped reference reward."""
    if path is None:
        shipped = shipped_reward_path(task)
        if not shipped.is_file():
            raise RewardFileError(
                f"no shipped reward for task {task!r} (shipped: {', '.join(shipped_tasks())}); "
                f"pass a reward file (`lgrl reward check {task} FILE`, load_reward(task, path)) or "
                f"make one with `lgrl reward generate {task} --llm openai --out FILE`"
            )
        path = shipped
    file = Path(path)
    try:
        source = read_text_at_most(file, MAX_SOURCE_CHARS)
    except FileNotFoundError:
        raise RewardFileError(f"reward file {file} does not exist") from None
    except TextTooLongError:
        raise RewardFileError(
            f"reward file {file} is longer than {MAX_SOURCE_CHARS} characters, the limit for "
            "reward code"
        ) from None
    except (OSError, UnicodeDecodeError) as err:
        raise RewardFileError(f"cannot read reward file {file}: {err}") from None
    return RewardCode(task, source, str(file))


def save_reward(source: str, path: str | os.PathLike[str]) -> Path:
    """Write a reward file atomically."""
    try:
        return atomic_write_text(path, source)
    except OSError as err:
        raise RewardFileError(f"cannot write reward file {path}: {err.strerror or err}") from None
