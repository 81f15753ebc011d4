"""``sample_efficiency.png``: the paper's Fig. 3 layout, one panel per task and plan set.

Each trained method is its mean success over seeds against env steps, with the 95 % confidence
band over seeds when there is more than one; LLM-only is a dashed horizontal line, as in every
run's own plot. A method keeps its colour in every panel, so panels compare at a glance.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from lgrl.bench.results import (  # noqa: E402
    Panel,
    RunRecord,
    groups,
    llm_only,
    mean_curve,
    panel_title,
)
from lgrl.fileio import atomic_write_bytes  # noqa: E402


def plot_sample_efficiency(
    records: Sequence[RunRecord],
    path: Path,
    panels: Sequence[Panel],
    labels: dict[str, str] | None = None,
) -> Path:
    """Draw a panel per (task, plan set, episode length) of ``panels`` (even before any run has finished) and
    write the figure atomically; ``labels`` maps a method's name to its legend entry."""
    labels = labels or {}
    fig, axes = plt.subplots(1, len(panels), figsize=(5.6 * len(panels), 4.3), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    by_group = groups(records)
    methods = list(dict.fromkeys(r.method for r in records))
    most_seeds = 1
    for ax, panel in zip(axes[0], panels, strict=True):
        mine = by_group.get(panel, {})
        for method, runs in mine.items():
            curve = mean_curve(runs)
            colour = colours[methods.index(method) % len(colours)]
            steps = [p.step for p in curve]
            label = labels.get(method, method)
            ax.plot(steps, [p.mean for p in curve], marker="o", ms=3, color=colour, label=label)
            if len(runs) > 1:
                most_seeds = max(most_seeds, len(runs))
                ax.fill_between(
                    steps, [p.low for p in curve], [p.high for p in curve], color=colour, alpha=0.2
                )
        base = llm_only([r for runs in mine.values() for r in runs])
        if base is not None:
            ax.axhline(base, linestyle="--", color="gray", label=f"LLM-only ({base:.2f})")
        ax.set(
            xlabel="environment steps",
            ylabel="evaluation success rate",
            ylim=(-0.02, 1.02),
            title=panel_title(panel),
        )
        if not mine:
            ax.text(0.5, 0.5, "no finished runs yet", ha="center", transform=ax.transAxes)
        ax.set_xlim(left=0)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize="small")
    band = ", band: 95 % confidence interval over seeds" if most_seeds > 1 else ""
    fig.suptitle(f"Sample efficiency: mean over seeds{band}")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(path, buffer.getvalue())
