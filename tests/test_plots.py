"""Run plots: the affordance figure draws every multi-alternative primitive, and step ticks stay
short at any budget."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt

from lgrl.report.plots import plot_selector, plot_success, steps_axis


def test_step_ticks_are_short_and_few() -> None:
    fig, ax = plt.subplots()
    ax.plot([0, 140_000], [0, 1])
    steps_axis(ax)
    fig.canvas.draw()
    labels = [t.get_text() for t in ax.get_xticklabels() if t.get_text()]
    plt.close(fig)
    assert 2 <= len(labels) <= 7
    assert all(len(label) <= 5 for label in labels), labels
    assert any(label.endswith("k") for label in labels)


def test_affordance_plot_covers_each_primitive_with_alternatives(tmp_path: Path) -> None:
    rows = [
        {"step": float(step), "success_rate": 0.5, **selector_row(step)}
        for step in (0, 20_000, 40_000)
    ]
    names = [("pick(Box)", ["side", "top"]), ("transport(Box, Cupboard)", ["up", "lying"])]
    out = plot_selector(rows, tmp_path / "aff.png", "title", names)
    assert out is not None and out.stat().st_size > 10_000
    single = [{"step": 0.0, "selector/p0_0": 1.0}]
    assert plot_selector(single, tmp_path / "none.png", "title") is None  # nothing to choose
    assert plot_success(rows, 0.3, tmp_path / "s.png", "t", "TD3-dense").exists()


def selector_row(step: int) -> dict[str, float]:
    p = min(0.5 + step / 100_000, 0.88)
    return {
        f"selector/{kind}{j}_{i}": (p if i == 0 else 1 - p)
        for kind in "pvc"
        for j in (0, 1)
        for i in (0, 1)
    }
