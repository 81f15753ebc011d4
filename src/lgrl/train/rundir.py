"""The layout of a run directory and safe reads/writes of its files.

```
RUN/config.json         the TrainConfig used          RUN/plan.json       the plan used
RUN/metrics.csv         one row per evaluation         RUN/tb/             TensorBoard events
RUN/checkpoints/last.pt latest checkpoint (atomic)     RUN/result.json     final figures
RUN/plots/*.png         learning curves                RUN/videos/*.mp4    evaluation episodes
RUN/provenance.json     code commit, versions, machine (one record per start or resume)
RUN/.lock               held by the process writing the run (lgrl.train.rundir.RunDir.claim)
```

A run claims its folder for as long as its process writes it: an exclusive ``flock`` on
``RUN/.lock``, which holds the claimant's pid for the message a second writer is refused with.
The kernel drops the lock when the process ends, however it ends, so a killed run leaves no
stale claim. A new run starts only in a folder that is empty (or missing): files there that are
no run (a user's own, a start killed before its first checkpoint) are not overwritten unless the
caller says so (``lgrl train --overwrite``).
"""

from __future__ import annotations

import csv
import errno
import fcntl
import io
import json
import os
import shutil
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import torch
from tqdm import tqdm

from lgrl import provenance
from lgrl.errors import LgrlError
from lgrl.fileio import (
    OWN_FILE_LIMIT_CHARS,
    FileTooLargeError,
    atomic_write_text,
    folder_entries,
    read_text_at_most,
    some_names,
)


class RunDirError(LgrlError, ValueError):
    """A run directory that is missing, incomplete or corrupt."""


@dataclass(frozen=True)
class ResumePoint:
    """Where a resumed start goes on from, kept in its provenance record: benchmark rows report
    resumes, and a resume without the stored experience refilled its buffer there."""

    step: int
    experience_restored: bool


#: The lock file's name inside a run folder; it is no part of the run.
LOCK_NAME = ".lock"


class RunClaim:
    """The open, locked ``RUN/.lock`` of this process; :meth:`release` gives the folder up,
    removing the lock file (and the folders the claim made, when nothing was written there)."""

    def __init__(self, root: Path, handle: IO[str], made: list[Path]) -> None:
        self.root, self._handle, self._made = root, handle, made

    def release(self) -> None:
        if self._handle.closed:
            return
        # Removed while still locked: a process that opened it meanwhile finds, once it holds
        # the lock, that the file is gone, and claims the folder's new one (RunDir.claim).
        (self.root / LOCK_NAME).unlink(missing_ok=True)
        for folder in self._made:  # the run's folder first, then the parents made for it
            try:
                folder.rmdir()
            except OSError:  # not empty: a run was written there
                break
        self._handle.close()  # closing the file drops the lock


class RunDir:
    def __init__(self, root: str | Path):
        self.root = Path(root)

    def claim(self) -> RunClaim:
        """Lock this folder (made if missing) for this process, or refuse in one line naming the
        process that holds it: two processes writing one run would mix their files."""
        while True:
            made = [p for p in (self.root, *self.root.parents) if not p.exists()]
            self.root.mkdir(parents=True, exist_ok=True)
            lock = self.root / LOCK_NAME
            try:
                handle = lock.open("a+", encoding="utf-8")
            except FileNotFoundError:  # the folder was removed by a claim given up meanwhile
                continue
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as err:
                handle.seek(0)
                holder = handle.read(32).strip()
                holder = holder if holder.isdigit() else "unknown"  # a pid, not what was put there
                handle.close()
                if err.errno not in (errno.EAGAIN, errno.EACCES):
                    raise
                raise RunDirError(
                    f"{self.root} is being written by another process (pid {holder}); wait "
                    "for it to end, stop it, or choose another --out"
                ) from None
            if _same_file(handle, lock):
                break
            handle.close()  # locked a lock file removed meanwhile: claim the new one
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        return RunClaim(self.root, handle, made)

    @contextmanager
    def claimed(self) -> Iterator[None]:
        """:meth:`claim` for the block."""
        held = self.claim()
        try:
            yield
        finally:
            held.release()

    @property
    def layout(self) -> tuple[Path, ...]:
        """Every file and folder a run writes here (what ``--overwrite`` removes), but an
        ExploRLLM run's ``code/``: its LLM-written code policy, written before the run starts."""
        return (
            self.config, self.plan, self.metrics, self.result, self.checkpoint.parent,
            self.tensorboard, self.plots, self.videos, self.provenance,
        )  # fmt: skip

    def clear(self) -> None:
        """Remove a run's files and folders from here (never anything else): a new run then
        starts without another run's events, rows or checkpoint mixed into its own."""
        for path in self.layout:
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink(missing_ok=True)

    config = property(lambda self: self.root / "config.json")
    plan = property(lambda self: self.root / "plan.json")
    metrics = property(lambda self: self.root / "metrics.csv")
    result = property(lambda self: self.root / "result.json")
    checkpoint = property(lambda self: self.root / "checkpoints" / "last.pt")
    tensorboard = property(lambda self: self.root / "tb")
    plots = property(lambda self: self.root / "plots")
    videos = property(lambda self: self.root / "videos")
    provenance = property(lambda self: self.root / "provenance.json")

    def check_start(self, resume: bool, overwrite: bool = False) -> None:
        """Refuse, writing nothing, a start that cannot go here: a resume without a checkpoint;
        a new run over one that holds a checkpoint or a result, or into a folder holding
        anything else, unless ``overwrite`` (the run's own files are then replaced)."""
        if resume:
            if not self.checkpoint.exists():
                raise RunDirError(f"nothing to resume in {self.root}: {self.checkpoint} is missing")
            return
        if overwrite:
            return
        if self.checkpoint.exists() or self.result.exists():
            raise RunDirError(
                f"{self.root} already holds a run; pass --resume, --overwrite to replace it, or "
                "choose another --out"
            )
        found = folder_entries(self.root, besides=(LOCK_NAME,))
        if found:
            raise RunDirError(
                f"{self.root} holds files but no run ({some_names(found)}); choose another --out, "
                "empty it, or pass --overwrite to start a run there (replacing a run's files only)"
            )

    def start(
        self, config: dict[str, Any], resume: ResumePoint | None = None, overwrite: bool = False
    ) -> None:
        """Begin a run here (write ``config``), or go on with the one here from ``resume``;
        either way append one provenance record of this process's code version (and, on a
        resume, where it went on from). A directory that already holds a run is never
        overwritten unless ``overwrite`` says so (its run's files are removed first):
        resuming is asked for, or another one chosen."""
        if resume is None and overwrite:
            self.clear()
        if resume is None:
            if self.checkpoint.exists() or self.result.exists():
                raise RunDirError(f"{self.root} already holds a run; choose another --out")
            self.root.mkdir(parents=True, exist_ok=True)
            self.write_json(self.config, config)
        elif not self.checkpoint.exists():
            raise RunDirError(f"nothing to resume in {self.root}: {self.checkpoint} is missing")
        self.record_provenance(resume)

    def record_provenance(self, resume: ResumePoint | None = None) -> None:
        """Append this start's code version and, on a resume, its step and whether the
        checkpoint gave back the stored experience; warn when a resume runs other code than the
        start."""
        records = self.read_json(self.provenance) if self.provenance.exists() else []
        now = provenance.collect() | {"resume": resume is not None}
        if resume is not None:
            now |= {
                "resumed_from_step": resume.step,
                "experience_restored": resume.experience_restored,
            }
        if records and records[0].get("git_commit") != now["git_commit"]:
            tqdm.write(
                f"warning: {self.root} was started with code {records[0].get('git_commit')} and "
                f"resumes with {now['git_commit']}; provenance.json records both",
                file=sys.stderr,
            )
        self.write_json(self.provenance, [*records, now])

    def write_json(self, path: Path, data: Any) -> None:
        atomic_write_text(path, json.dumps(data, indent=2, default=str) + "\n")

    def read_json(self, path: Path) -> Any:
        try:
            return json.loads(self._read_text(path))
        except FileNotFoundError:
            raise RunDirError(
                f"{self.root} is not a run directory: {path.name} is missing"
            ) from None
        except json.JSONDecodeError as err:
            raise RunDirError(
                f"{path} is corrupt ({err.msg} at line {err.lineno}); re-run training"
            ) from None

    def _read_text(self, path: Path) -> str:
        """A run file's text, refused in one line when it cannot be one (too large, not
        UTF-8) before anything parses it."""
        try:
            return read_text_at_most(path, OWN_FILE_LIMIT_CHARS)
        except (FileTooLargeError, UnicodeDecodeError) as err:
            why = "not UTF-8 text" if isinstance(err, UnicodeDecodeError) else str(err)
            raise RunDirError(
                f"{path} is no file a run writes ({why}); restore it, or re-run training"
            ) from None

    def load_checkpoint(self) -> dict[str, Any]:
        if not self.checkpoint.exists():
            raise RunDirError(
                f"{self.root} has no checkpoint ({self.checkpoint} is missing); train first"
            )
        try:
            checkpoint: dict[str, Any] = torch.load(
                self.checkpoint, map_location="cpu", weights_only=True
            )
            return checkpoint
        except Exception as err:
            raise RunDirError(
                f"checkpoint {self.checkpoint} is corrupt ({type(err).__name__}); restore it, "
                "or train anew into another --out (without --resume)"
            ) from None

    def write_metrics(self, rows: list[dict[str, Any]]) -> None:
        """Rewrite metrics.csv from all rows (atomic; the set of columns may grow over a run)."""
        columns: list[str] = []
        for row in rows:
            columns += [k for k in row if k not in columns]
        lines = [",".join(columns)]
        for row in rows:
            lines.append(",".join(_csv_cell(row.get(k, "")) for k in columns))
        atomic_write_text(self.metrics, "\n".join(lines) + "\n")

    def read_metrics(self) -> list[dict[str, float]]:
        if not self.metrics.exists():
            return []
        text = self._read_text(self.metrics)
        try:
            rows = csv.DictReader(io.StringIO(text, newline=""))
            return [{k: float(v) for k, v in row.items() if v != ""} for row in rows]
        except (ValueError, TypeError) as err:  # a cell that is no number
            raise RunDirError(f"{self.metrics} is corrupt ({err}); re-run training") from None


def _same_file(handle: IO[str], path: Path) -> bool:
    """Whether ``path`` still names the open file ``handle`` (not removed or replaced)."""
    try:
        here = path.stat()
    except FileNotFoundError:
        return False
    mine = os.fstat(handle.fileno())
    return (mine.st_dev, mine.st_ino) == (here.st_dev, here.st_ino)


def _csv_cell(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)
