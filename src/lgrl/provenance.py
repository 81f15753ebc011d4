"""What produced a run: package versions, the git commit of the code, the machine.

Written into every run directory so a figure can be traced to the code that measured it; a
resumed run whose code has changed since it started says so instead of silently mixing versions.
"""

from __future__ import annotations

import datetime
import functools
import hashlib
import importlib.metadata
import os
import platform
import subprocess
from pathlib import Path
from typing import Any


def package_version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def git_commit(path: Path | None = None) -> str | None:
    """``<sha>`` or ``<sha>+dirty`` of the checkout holding the code; None outside git."""
    where = str(path or Path(__file__).resolve().parent)
    try:
        sha = subprocess.run(
            ["git", "-C", where, "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", where, "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{sha}+dirty" if dirty else sha


@functools.cache
def process_commit() -> str | None:
    """The commit of the code this process runs, read once, at its first provenance record: a
    long process (a benchmark training run after run) keeps naming the code it loaded, even when
    the checkout moves on while it runs."""
    return git_commit()


#: Parts of the library that do not change what a run measures (the benchmark's report, the
#: command line, this record of versions): a change there does not make earlier results
#: "other code".
NOT_TRAINING_CODE = ("bench", "cli", "provenance.py")


def code_tree(commit: str = "HEAD", path: Path | None = None) -> str | None:
    """A hash of the library's training code (``src/lgrl`` without :data:`NOT_TRAINING_CODE`) at
    ``commit`` (a ``+dirty`` suffix is ignored): two results made by the same training code share
    it, whatever else changed. None outside git or for an unknown commit."""
    where = str(path or Path(__file__).resolve().parent)
    sha = commit.removesuffix("+dirty")
    try:
        listing = subprocess.run(
            ["git", "-C", where, "ls-tree", "--full-tree", sha, "src/lgrl/"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    kept = [
        line for line in listing.splitlines() if line.rsplit("/", 1)[-1] not in NOT_TRAINING_CODE
    ]
    if not kept:
        return None
    return hashlib.sha256("\n".join(kept).encode()).hexdigest()


def collect() -> dict[str, Any]:
    """The provenance record of this process's code and machine."""
    return {
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "git_commit": process_commit(),
        "lgrl": package_version("lgrl"),
        "python": platform.python_version(),
        "torch": package_version("torch"),
        "mani_skill": package_version("mani-skill"),
        "sapien": package_version("sapien"),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
    }
