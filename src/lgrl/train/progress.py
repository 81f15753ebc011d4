"""A training's progress: a redrawn bar on a terminal, plain lines in a log.

tqdm redraws its bar many times a second; piped to a file (a scheduler's log, CI, ``main.sh >
log``) every redraw stays, hundreds of kilobytes for one short run. Without a terminal on stderr
the bar is off and a run prints one line per evaluation instead, plus at most one line every
``heartbeat_s`` seconds between evaluations, so a slow run still shows it is alive.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

from tqdm import tqdm

#: Least seconds between two progress lines of a run without a terminal (evaluations aside).
HEARTBEAT_S = 30.0


class Progress:
    """``update(n)`` per env step, ``report(step, **fields)`` per evaluation, ``close()``."""

    def __init__(
        self,
        total: int,
        initial: int,
        desc: str,
        stream: TextIO | None = None,
        heartbeat_s: float = HEARTBEAT_S,
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.interactive = self.stream.isatty()
        self.total, self.step, self.desc = total, initial, desc
        self.heartbeat_s = heartbeat_s
        self._last_line = time.monotonic()
        self._fields: dict[str, str] = {}
        self.bar = tqdm(
            total=total,
            initial=initial,
            unit="step",
            desc=desc,
            dynamic_ncols=True,
            file=self.stream,
            disable=not self.interactive,
        )

    def update(self, n: int) -> None:
        self.step += n
        self.bar.update(n)
        if not self.interactive and time.monotonic() - self._last_line >= self.heartbeat_s:
            self._line(evaluation=False)

    def report(self, **fields: Any) -> None:
        """An evaluation's figures: the bar's postfix, or one line."""
        self._fields = {k: str(v) for k, v in fields.items()}
        if self.interactive:
            self.bar.set_postfix(**self._fields)
        else:
            self._line(evaluation=True)

    def close(self) -> None:
        self.bar.close()

    def _line(self, evaluation: bool) -> None:
        figures = ", ".join(f"{k} {v}" for k, v in self._fields.items())
        if figures:
            figures = f", {figures}" if evaluation else f" (last evaluation: {figures})"
        print(f"{self.desc}: step {self.step}/{self.total}{figures}", file=self.stream, flush=True)
        self._last_line = time.monotonic()
