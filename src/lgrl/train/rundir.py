"""The layout of a run directory and safe reads/writes of its files.

```
RUN/config.json         the TrainConfig used          RUN/plan.json       the plan used
RUN/metrics.csv         one row per evaluation         RUN/tb/             TensorBoard events
RUN/checkpoints/last.pt latest checkpoint (atomic)     RUN/result.json     final figures
RUN/plots/*.png         learning curves                RUN/videos/*.mp4    evaluation episodes
RUN/provenance.json     code commit, versions, machine (one record per start or resume)
```
"""

from __future__ import annotations

import csv
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from lgrl import provenance
from lgrl.errors import LgrlError
from lgrl.fileio import atomic_write_text


class RunDirError(LgrlError, ValueError):
    """A run directory that is missing, incomplete or corrupt."""


@dataclass(frozen=True)
class ResumePoint:
    """Where a resumed start goes on from, kept in its provenance record: benchmark rows report
    resumes, and a resume without the stored experience refilled its buffer there."""

    step: int
    experience_restored: bool


class RunDir:
    def __init__(self, root: str | Path):
        self.root = Path(root)

    config = property(lambda self: self.root / "config.json")
    plan = property(lambda self: self.root / "plan.json")
    metrics = property(lambda self: self.root / "metrics.csv")
    result = property(lambda self: self.root / "result.json")
    checkpoint = property(lambda self: self.root / "checkpoints" / "last.pt")
    tensorboard = property(lambda self: self.root / "tb")
    plots = property(lambda self: self.root / "plots")
    videos = property(lambda self: self.root / "videos")
    provenance = property(lambda self: self.root / "provenance.json")

    def check_start(self, resume: bool) -> None:
        """Refuse, writing nothing, a start that :meth:`start` would refuse: a resume without a
        checkpoint, or a new run over one that holds a checkpoint or a result."""
        if resume:
            if not self.checkpoint.exists():
                raise RunDirError(f"nothing to resume in {self.root}: {self.checkpoint} is missing")
        elif self.checkpoint.exists() or self.result.exists():
            raise RunDirError(
                f"{self.root} already holds a run; pass --resume or choose another --out"
            )

    def start(self, config: dict[str, Any], resume: ResumePoint | None = None) -> None:
        """Begin a run here (write ``config``), or go on with the one here from ``resume``;
        either way append one provenance record of this process's code version (and, on a
        resume, where it went on from). A directory that already holds a run is never
        overwritten: resuming is asked for, or another one chosen."""
        self.check_start(resume is not None)
        if resume is None:
            self.root.mkdir(parents=True, exist_ok=True)
            self.write_json(self.config, config)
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
            return json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise RunDirError(
                f"{self.root} is not a run directory: {path.name} is missing"
            ) from None
        except json.JSONDecodeError as err:
            raise RunDirError(
                f"{path} is corrupt ({err.msg} at line {err.lineno}); re-run training"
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
        try:
            with self.metrics.open(newline="") as f:
                rows = csv.DictReader(f)
                return [{k: float(v) for k, v in row.items() if v != ""} for row in rows]
        except (ValueError, TypeError, UnicodeDecodeError) as err:  # a cell that is no number
            raise RunDirError(f"{self.metrics} is corrupt ({err}); re-run training") from None


def _csv_cell(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)
