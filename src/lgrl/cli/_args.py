"""Argument types shared by the commands: each checks its value where argparse reads it, so a bad
number or path is refused in one line before any work starts (not as a traceback after a run).

argparse's own ``type=int`` takes any integer; these add the range a command needs. The path
types check only what can be known before writing (a folder where a file goes, a file where a
folder goes); the write itself stays atomic (:mod:`lgrl.fileio`).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from lgrl.errors import InvalidOptionError
from lgrl.fileio import cannot_write_into, file_in_the_way
from lgrl.plaintext import first_control_character

#: numpy's and ManiSkill's seeds are unsigned 32-bit integers.
MAX_SEED = 2**32 - 1


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def seed(text: str) -> int:
    """A seed in [0, 2**32 - 1]."""
    value = _integer(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"seed {value} is outside [0, 2**32 - 1]")
    return value


def at_least(minimum: int, maximum: int | None = None) -> Callable[[str], int]:
    """An integer >= ``minimum`` (1 for counts that must be positive, 0 for ones that may be 0),
    and <= ``maximum`` where one is given."""

    def check(text: str) -> int:
        value = _integer(text)
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value} is below {minimum}; give {minimum} or more")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"{value} is above {maximum}; give {maximum} or less")
        return value

    check.__name__ = f"integer >= {minimum}"  # argparse names the type in its messages
    return check


positive_int = at_least(1)
non_negative_int = at_least(0)


def positive_float(text: str) -> float:
    """A finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"{text} is not a number above 0")
    return value


def positive_float_at_most(maximum: float) -> Callable[[str], float]:
    """A :func:`positive_float` <= ``maximum``."""

    def check(text: str) -> float:
        value = positive_float(text)
        if value > maximum:
            raise argparse.ArgumentTypeError(
                f"{value:g} is above {maximum:g}; give {maximum:g} or less"
            )
        return value

    check.__name__ = f"number in (0, {maximum:g}]"
    return check


def plain_name(text: str) -> str:
    """A non-blank name on one line (a model name goes into file headers and requests, where a
    newline or escape would break out of its line)."""
    if first_control_character(text) is not None:
        raise argparse.ArgumentTypeError(f"{text!r} contains a control character (newline, tab)")
    return non_empty(text)


def non_empty(text: str) -> str:
    """A text that is not blank (an empty instruction or model name would be sent as is)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("is empty; give a text or leave the option out")
    return text


def output_file(text: str) -> Path:
    """A file to write: not an existing folder, and not under a file."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a folder; give a file path")
    blocking = file_in_the_way(path.parent)
    if blocking is not None:
        raise argparse.ArgumentTypeError(f"{blocking} is a file, so {path} cannot be written")
    _writable(path.parent)
    return path


def _writable(folder: Path) -> None:
    """Refused now rather than after the work whose output would have gone there."""
    why = cannot_write_into(folder)
    if why is not None:
        raise argparse.ArgumentTypeError(f"{why}; give a path you can write to")


def output_file_ending(*suffixes: str) -> Callable[[str], Path]:
    """An :func:`output_file` whose name ends in one of ``suffixes`` (the format it is written
    in: a .npz is never written under a .json name)."""

    def check(text: str) -> Path:
        path = output_file(text)
        if path.suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(
                f"{path} does not end in {' or '.join(suffixes)}, the format it is written in"
            )
        return path

    check.__name__ = f"{'/'.join(suffixes)} file"
    return check


def output_file_or_stdout(text: str) -> str:
    """A file to write, or ``-`` for standard output."""
    return text if text == "-" else str(output_file(text))


def output_dir(text: str) -> Path:
    """A folder to write into: not an existing file, and not under a file."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a file; give a folder")
    blocking = file_in_the_way(path.parent)
    if blocking is not None:
        raise argparse.ArgumentTypeError(f"{blocking} is a file, so {path} cannot be made")
    _writable(path)
    return path


def add_overwrite_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--overwrite", action="store_true", help="replace the --out file if it exists"
    )


def check_overwrite(path: Path, overwrite: bool) -> None:
    """Refuse, before any work, to replace a file that cost work to make (demonstrations, an
    LLM's answer) unless ``--overwrite`` says so."""
    if path.exists() and not overwrite:
        raise InvalidOptionError(f"{path} exists; give another --out, or --overwrite to replace it")


class HelpFormatter(argparse.HelpFormatter):
    """The help layout of every ``lgrl`` command: helps start in a column wide enough for most
    flags (one line each), an option's value is named by its kind (N: a count, X: a number, FILE,
    DIR; a command names others: S for seconds, URL, TASK), and each option's default is shown
    where its help does not state it already."""

    def __init__(
        self,
        prog: str,
        indent_increment: int = 2,
        max_help_position: int = 28,
        width: int | None = None,
    ) -> None:
        super().__init__(prog, indent_increment, max_help_position, width)

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if not action.option_strings or "default" in text or not shows_default(action):
            return text
        return f"{text} (default: %(default)s)"

    def _get_default_metavar_for_optional(self, action: argparse.Action) -> str:
        return value_kind(action)


def shows_default(action: argparse.Action) -> bool:
    """Whether an option's default is a value worth printing (a flag's False, an unset None or
    an empty list is not: its help says what leaving it out means)."""
    unset = action.default is None or action.default is False or action.default == []
    return not unset and action.default != argparse.SUPPRESS and action.nargs != 0


def value_kind(action: argparse.Action) -> str:
    """The metavar an option's value gets from its type: N, X, FILE, DIR (else its name)."""
    kind = action.type
    name = getattr(kind, "__name__", "")
    if kind is int or kind is seed or name.startswith("integer"):
        return "N"
    if kind is float or kind is positive_float or name.startswith("number"):
        return "X"
    if kind is output_dir:
        return "DIR"
    if kind in (output_file, output_file_or_stdout) or name.endswith("file"):
        return "FILE"
    return action.dest.upper()
