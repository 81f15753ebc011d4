"""Learning-curve plots from a run's metrics rows (matplotlib, headless)."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import FuncFormatter, MaxNLocator  # noqa: E402

_SELECTOR_KEY = re.compile(r"^selector/(p|v|c|chosen|success)(\d+)_(\d+)$")
#: The selector's curves, in the figure's column order, with their axis labels.
_SELECTOR_PANELS = {
    "p": "selection probability p",
    "v": "critic value V (mean over selections)",
    "c": "uncertainty c",
    "chosen": "share of the training episodes",
    "success": "training success (recent episodes)",
}


def plot_success(
    rows: list[dict[str, float]],
    llm_only: float | None,
    path: Path,
    title: str,
    label: str = "LGRL",
    baseline_label: str = "LLM-only",
    phase_start: tuple[int, str] | None = None,
) -> Path:
    """Evaluation success vs env steps, with the LLM-only (or another baseline's) success as a
    dashed line; ``phase_start`` (step, name) marks where a training phase begins."""
    fig, ax = plt.subplots(figsize=(6, 4))
    steps = [r["step"] for r in rows if "success_rate" in r]
    ax.plot(
        steps, [r["success_rate"] for r in rows if "success_rate" in r], marker="o", label=label
    )
    if llm_only is not None:
        ax.axhline(
            llm_only, linestyle="--", color="gray", label=f"{baseline_label} ({llm_only:.2f})"
        )
    if phase_start is not None:
        ax.axvline(phase_start[0], linestyle=":", color="black", label=phase_start[1])
    ax.set(
        xlabel="environment steps",
        ylabel="evaluation success rate",
        ylim=(-0.02, 1.02),
        title=title,
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    steps_axis(ax)
    return _save(fig, path)


def plot_selector(
    rows: list[dict[str, float]],
    path: Path,
    title: str,
    names: list[tuple[str, list[str]]] | None = None,
) -> Path | None:
    """Per-alternative selection probability p, value V and uncertainty c over training (Fig. 5),
    and the outcomes: each alternative's share of the training episodes and their success.

    ``names``: per primitive, its call (``pick(Peg)``) and its alternatives' descriptions, which
    title the rows and label the curves. Only primitives with more than one alternative are drawn;
    returns None when there are none.
    """
    series: dict[tuple[int, str], dict[int, list[tuple[float, float]]]] = {}
    for row in rows:
        for key, value in row.items():
            match = _SELECTOR_KEY.match(key)
            if match:
                kind, j, i = match.group(1), int(match.group(2)), int(match.group(3))
                series.setdefault((j, kind), {}).setdefault(i, []).append((row["step"], value))
    primitives = sorted({j for (j, _), alts in series.items() if len(alts) > 1})
    if not primitives:
        return None
    kinds = list(_SELECTOR_PANELS)
    fig, axes = plt.subplots(
        len(primitives), len(kinds), figsize=(21, 3.4 * len(primitives) + 0.6), squeeze=False
    )
    for row_axes, j in zip(axes, primitives, strict=True):
        call, descriptions = names[j] if names and j < len(names) else (f"primitive {j}", [])
        for ax, kind in zip(row_axes, kinds, strict=True):
            for i, points in sorted(series.get((j, kind), {}).items()):
                label = _wrap(descriptions[i]) if i < len(descriptions) else f"alternative {i}"
                ax.plot([s for s, _ in points], [v for _, v in points], label=label)
            ax.set(xlabel="environment steps", ylabel=_SELECTOR_PANELS[kind])
            if kind in ("p", "chosen", "success"):
                ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=0.3)
            steps_axis(ax)
        row_axes[0].set_title(f"step {j + 1}: {call}", loc="left")
        row_axes[0].legend(fontsize="small")
    fig.suptitle(title)
    return _save(fig, path)


def steps_axis(ax: Axes) -> None:
    """Env-step ticks that stay readable at any budget: at most 6, written 20k, 1.5M."""

    def short(x: float, _: object) -> str:
        for scale, suffix in ((1e6, "M"), (1e3, "k")):
            if abs(x) >= scale:
                return f"{x / scale:g}{suffix}"
        return f"{x:g}"

    ax.xaxis.set_major_locator(MaxNLocator(6))
    ax.xaxis.set_major_formatter(FuncFormatter(short))


def _wrap(text: str, width: int = 38) -> str:
    """A description on lines of at most ``width`` characters, for a legend."""
    return "\n".join(textwrap.wrap(text, width)) or text


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
