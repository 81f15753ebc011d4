"""Atomic file writes: readers (and a crash mid-write) see the old file or the new one, never half.

Run directories hold checkpoints, metrics and results that a killed run must not corrupt.
Also where a write cannot happen at all (:func:`file_in_the_way`), checked before any work.
"""

from __future__ import annotations

import io
import os
import stat
import tempfile
from pathlib import Path
from typing import Any


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temporary file in the same folder and ``os.replace``."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def file_in_the_way(folder: Path) -> Path | None:
    """The file that stops ``folder`` from being a folder: itself, or the first existing path
    above it, when that is a file; None when the folder exists or can be made."""
    for path in (folder, *folder.parents):
        if path.exists():
            return None if path.is_dir() else path
    return None


def folder_entries(folder: Path, besides: tuple[str, ...] = ()) -> list[str]:
    """The names in ``folder`` but ``besides``, sorted; none when it is no folder. A new run or
    benchmark starts only where this is empty: it would write among, or over, the user's files."""
    if not folder.is_dir():
        return []
    return sorted(p.name for p in folder.iterdir() if p.name not in besides)


def some_names(names: list[str], most: int = 3) -> str:
    """The first ``most`` of ``names``, for a message (``a, b, c, ...`` when there are more)."""
    return ", ".join(names[:most]) + (", ..." if len(names) > most else "")


def cannot_write_into(folder: Path) -> str | None:
    """Why nothing could be written into ``folder`` (made if need be), checked before any work
    by creating a nameless temporary file in its nearest existing folder: None when it can.
    Permissions alone do not tell (root may write anywhere by them, yet not into /proc)."""
    for path in (folder, *folder.parents):
        if path.is_dir():
            try:
                with tempfile.TemporaryFile(dir=path):
                    return None
            except OSError as err:
                return f"{path} cannot be written into ({err.strerror or err})"
    return None


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_torch_save(path: str | os.PathLike[str], obj: dict[str, Any]) -> Path:
    """``torch.save`` made atomic. Save only tensors and plain containers: loaders use
    ``torch.load(weights_only=True)``, which refuses arbitrary pickled objects."""
    import torch  # local: the LLM layer uses this module and should not pull in torch

    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return atomic_write_bytes(path, buffer.getvalue())


#: The most characters read of a JSON or CSV file lgrl writes for itself (a run's config,
#: result, provenance and metrics, benchmark rows, caches): each is kilobytes to a few megabytes;
#: the limit keeps a huge file put in its place from being read whole before it is refused.
OWN_FILE_LIMIT_CHARS = 64_000_000


class FileTooLargeError(ValueError):
    """A file larger than its reader takes."""


class TextTooLongError(FileTooLargeError):
    """A text file longer than its reader takes."""


def read_text_at_most(path: str | os.PathLike[str], limit_chars: int) -> str:
    """The file's text, refused past ``limit_chars``: read no further than that, so a device
    (``/dev/zero``) or a huge file named by mistake costs no memory before the refusal."""
    with open(path, encoding="utf-8") as file:
        # A character takes at most 4 bytes: a regular file past that is refused unread.
        if _size(file.fileno()) > 4 * limit_chars:
            raise TextTooLongError(f"{path} is longer than {limit_chars:,} characters")
        text = file.read(limit_chars + 1)
    if len(text) > limit_chars:
        raise TextTooLongError(f"{path} is longer than {limit_chars:,} characters")
    return text


def read_bytes_at_most(path: str | os.PathLike[str], limit_bytes: int) -> bytes:
    """The file's bytes, refused past ``limit_bytes`` (read no further, as
    :func:`read_text_at_most`)."""
    with open(path, "rb") as file:
        if _size(file.fileno()) > limit_bytes:
            raise FileTooLargeError(f"{path} is larger than {limit_bytes:,} bytes")
        data = file.read(limit_bytes + 1)
    if len(data) > limit_bytes:
        raise FileTooLargeError(f"{path} is larger than {limit_bytes:,} bytes")
    return data


def _size(fd: int) -> int:
    """A regular file's size in bytes; 0 for what has none to tell (a device, a pipe), which
    is then read up to the limit and no further."""
    status = os.fstat(fd)
    return status.st_size if stat.S_ISREG(status.st_mode) else 0
