"""``sample_efficiency.png``: the paper's Fig. 3 layout, one panel per task.

Each trained method is its mean success over seeds against env steps, with the min-max band over
seeds when there is more than one; LLM-only is a dashed horizontal line, as in every run's own
plot. A method keeps its colour in every panel, so panels compare at a glance.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from lgrl.bench.results import RunRecord, llm_only, mean_curve  # noqa: E402
from lgrl.bench.spec import BenchSpec  # noqa: E402
from lgrl.fileio import atomic_write_bytes  # noqa: E402


def plot_sample_efficiency(spec: BenchSpec, records: Sequence[RunRecord], path: Path) -> Path:
    """Draw the figure (a panel per task, even before any run has finished) and write it
    atomically."""
    tasks = spec.tasks
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.6 * len(tasks), 4.3), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    methods = spec.method_specs
    for ax, task in zip(axes[0], tasks, strict=True):
        task_records = [r for r in records if r.task == task]
        for i, method in enumerate(m for m in methods if m.trained):
            curve = mean_curve([r for r in task_records if r.method == method.label])
            if not curve:
                continue
            colour = colours[i % len(colours)]
            steps = [p.step for p in curve]
            ax.plot(
                steps, [p.mean for p in curve], marker="o", ms=3, color=colour, label=method.display
            )
            if spec.seeds > 1:
                ax.fill_between(
                    steps, [p.low for p in curve], [p.high for p in curve], color=colour, alpha=0.2
                )
        base = llm_only(task_records)
        if base is not None and any(not m.trained for m in methods):
            ax.axhline(base, linestyle="--", color="gray", label=f"LLM-only ({base:.2f})")
        ax.set(
            xlabel="environment steps",
            ylabel="evaluation success rate",
            ylim=(-0.02, 1.02),
            title=task,
        )
        if not task_records:
            ax.text(0.5, 0.5, "no finished runs yet", ha="center", transform=ax.transAxes)
            ax.set_xlim(0, spec.steps[task])
        ax.set_xlim(left=0)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize="small")
    band = ", band: min-max over seeds" if spec.seeds > 1 else ""
    fig.suptitle(f"Sample efficiency: mean over {spec.seeds} seed(s){band}")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(path, buffer.getvalue())
