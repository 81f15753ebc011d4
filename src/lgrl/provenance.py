"""What produced a run: package versions, the git commit of the code, the machine.

Written into every run directory so a figure can be traced to the code that measured it; a
resumed run whose code has changed since it started says so instead of silently mixing versions.
"""

from __future__ import annotations

import datetime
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


def code_tree(commit: str = "HEAD", path: Path | None = None) -> str | None:
    """The git tree hash of the library's sources (``src/lgrl``) at ``commit`` (a ``+dirty``
    suffix is ignored): two results from the same library code share it, whatever else changed.
    None outside git or for an unknown commit."""
    where = str(path or Path(__file__).resolve().parent)
    sha = commit.removesuffix("+dirty")
    try:
        return subprocess.run(
            ["git", "-C", where, "rev-parse", f"{sha}:src/lgrl"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None


def collect() -> dict[str, Any]:
    """The provenance record of this process's code and machine."""
    return {
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "git_commit": git_commit(),
        "lgrl": package_version("lgrl"),
        "python": platform.python_version(),
        "torch": package_version("torch"),
        "mani_skill": package_version("mani-skill"),
        "sapien": package_version("sapien"),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
    }
