"""Where lgrl keeps what it can rebuild, under one root so that one variable moves every cache.

The root is ``$LGRL_CACHE_DIR``, else ``$XDG_CACHE_HOME/lgrl``, else ``~/.cache/lgrl`` (the XDG
base-directory convention). Each cache is one folder under it: ``llm`` for LLM answers
(:mod:`lgrl.llm.cache`), ``tasks`` for the task listing (:mod:`lgrl.envs.catalog`).
"""

from __future__ import annotations

import os
from pathlib import Path

from lgrl.errors import InvalidOptionError
from lgrl.fileio import file_in_the_way


def cache_root() -> Path:
    if env := os.environ.get("LGRL_CACHE_DIR"):
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "lgrl"


def cache_dir(kind: str) -> Path:
    """The folder of one cache (``llm``, ``tasks``) under :func:`cache_root`."""
    return cache_root() / kind


def check_cache_folder(folder: Path) -> Path:
    """``folder`` when a cache can be kept there; otherwise one line naming the file in the way
    (a cache that cannot be written would ask the LLM again on every run, silently)."""
    blocking = file_in_the_way(folder)
    if blocking is not None:
        raise InvalidOptionError(
            f"cache folder {folder} cannot be made: {blocking} is a file; set LGRL_CACHE_DIR "
            "(or --cache-dir) to a folder"
        )
    return folder
