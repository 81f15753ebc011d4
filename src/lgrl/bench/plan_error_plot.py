"""``plan_errors.png``: final success against the size of a plan's error, LLM-only beside LGRL.

One row of panels per task, one panel per kind of error (shift, turn, release). In a panel, each
(plan step, axis) of that kind is one colour: the trained method's mean final success over seeds
(solid, with the seeds' spread as a band when there are several) and the LLM-only success of the
same plans (dashed). The unchanged plan (``exact``) is size 0 of every line.
"""

from __future__ import annotations

import io
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402

from lgrl.bench.results import RunRecord, mean_interval  # noqa: E402
from lgrl.fileio import atomic_write_bytes  # noqa: E402

#: A derived plan's name (:attr:`lgrl.bench.plan_errors.PlanError.name`).
_NAME = re.compile(
    r"^s(?P<step>\d+)-(?P<kind>shift|turn|release)(?:-(?P<axis>[xyz]))?(?P<size>[+-].+)$"
)
EXACT = "exact"
_UNITS = {"shift": "target displaced (cm)", "turn": "turned (degrees)", "release": "height (cm)"}


@dataclass(frozen=True)
class ErrorPoint:
    """Where a derived plan sits in the figure."""

    kind: str
    line: str  # e.g. "step 2, x"
    magnitude: float  # cm or degrees


def parse_error(plan_set: str) -> ErrorPoint | None:
    """The figure's coordinates of a derived plan's name; None for any other plan set."""
    match = _NAME.match(plan_set)
    if match is None:
        return None
    kind, size = match["kind"], float(match["size"])
    axis = f", {match['axis']}" if match["axis"] else ""
    magnitude = abs(size) if kind == "turn" else abs(size) * 100.0
    return ErrorPoint(kind, f"step {match['step']}{axis}", magnitude)


def plan_error_records(records: Sequence[RunRecord]) -> bool:
    """Whether ``records`` are runs of a plan-errors benchmark (every plan set is a derived
    plan's name or ``exact``): their figure is this module's, not the sample-efficiency one."""
    return bool(records) and all(
        r.plan_set == EXACT or parse_error(r.plan_set) is not None for r in records
    )


#: The title of a plan-errors benchmark's table.
TABLE_TITLE = "Plan errors: success on plans with one known error"


def _final(record: RunRecord) -> float:
    return float(record.success[-1])


def plot_plan_errors(records: Sequence[RunRecord], path: Path) -> Path:
    """Draw the figure of the module docstring from finished runs and write it atomically."""
    tasks = list(dict.fromkeys(r.task for r in records)) or ["(no finished runs yet)"]
    kinds = [
        k for k in _UNITS if any((p := parse_error(r.plan_set)) and p.kind == k for r in records)
    ]
    kinds = kinds or ["shift"]
    fig, axes = plt.subplots(
        len(tasks), len(kinds), figsize=(5.4 * len(kinds), 3.9 * len(tasks)), squeeze=False
    )
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for row, task in zip(axes, tasks, strict=True):
        mine = [r for r in records if r.task == task]
        for ax, kind in zip(row, kinds, strict=True):
            _panel(ax, mine, kind, colours)
            ax.set(xlabel=_UNITS[kind], ylabel="final success", ylim=(-0.02, 1.02))
            ax.set_title(f"{task}: {kind}", loc="left")
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize="x-small", loc="best")
    fig.suptitle(
        "Plan errors: trained (solid, mean over seeds), LLM-only (dashed)", fontsize="medium"
    )
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    return atomic_write_bytes(path, buffer.getvalue())


def _panel(ax: Axes, records: Sequence[RunRecord], kind: str, colours: list[str]) -> None:
    """Every line of ``kind``: per (step, axis), size -> the trained methods' and LLM-only's."""
    exact = [r for r in records if r.plan_set == EXACT]
    lines: dict[str, dict[float, list[RunRecord]]] = {}
    for record in records:
        point = parse_error(record.plan_set)
        if point is not None and point.kind == kind:
            lines.setdefault(point.line, {}).setdefault(point.magnitude, []).append(record)
    for n, (line, by_size) in enumerate(sorted(lines.items())):
        colour = colours[n % len(colours)]
        if exact:
            by_size.setdefault(0.0, exact)
        sizes = sorted(by_size)
        for method in dict.fromkeys(r.method for runs in by_size.values() for r in runs):
            means, lows, highs, kept = [], [], [], []
            for size in sizes:
                finals = [_final(r) for r in by_size[size] if r.method == method]
                if finals:
                    mean, low, high = mean_interval(finals)
                    kept.append(size)
                    means.append(mean)
                    lows.append(low)
                    highs.append(high)
            ax.plot(kept, means, marker="o", ms=3, color=colour, label=f"{line} {method}")
            if len(kept) and any(h > lo for h, lo in zip(highs, lows, strict=True)):
                ax.fill_between(kept, lows, highs, color=colour, alpha=0.15)
        base = [
            (size, sum(r.llm_only for r in by_size[size]) / len(by_size[size])) for size in sizes
        ]
        ax.plot(
            [s for s, _ in base],
            [v for _, v in base],
            linestyle="--",
            color=colour,
            label=f"{line} LLM-only",
        )
