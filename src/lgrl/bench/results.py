"""The benchmark's numbers, read back from its run directories: ``curves.csv`` and ``table.md``.

Only finished runs (with ``result.json``) count: a run still training would pull the late
evaluation points of its method's mean towards fewer seeds. Everything is recomputed from the
files each time, so the report of a resumed or half-finished benchmark is the same as if it had run
in one go.

How the table reads a curve:

- **success at a budget** (25/50/75/100 % of the task's steps): per seed, the last evaluation at or
  before the budget, then the mean over seeds. "At or before" allows one batch of env steps
  (``num_envs - 1``) past the budget, because the trainer's counter moves ``num_envs`` at a time
  and the final evaluation of a budget that is not a multiple of it lands just after it.
- **steps to 0.8**: the first evaluation point at which the mean over seeds reaches 0.8.
- **mean over seeds** at a step: each seed's last evaluation at or before it (the seeds of a
  method share one evaluation schedule, so this is the plain mean; carrying a value forward only
  matters for a run resumed off the schedule).
- **LLM-only**: the base policy's success every run measures before training (``result.json``'s
  ``llm_only_success``), averaged per seed and then over seeds.
- **env steps/s**: the trainer's own throughput (evaluations included: the ``sps`` of the final
  row of ``metrics.csv``, measured since the run's last start or resume), mean over seeds.
"""

from __future__ import annotations

import csv
import io
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

from lgrl.bench.layout import BenchDir
from lgrl.bench.spec import LLM_ONLY, BenchSpec
from lgrl.fileio import atomic_write_text
from lgrl.train.rundir import RunDir

#: Budgets of the table's success columns, as fractions of the task's steps.
BUDGETS = (0.25, 0.5, 0.75, 1.0)
#: The success rate whose first crossing the table reports.
THRESHOLD = 0.8
CURVE_COLUMNS = ("task", "method", "seed", "step", "success_rate")


@dataclass(frozen=True)
class RunRecord:
    """What the report needs of one finished run."""

    task: str
    method: str
    seed: int
    steps: list[int]
    success: list[float]
    llm_only: float
    sps: float | None

    def value_at(self, budget: int) -> float | None:
        """Success at the last evaluation at or before ``budget`` (None before the first)."""
        found = None
        for step, value in zip(self.steps, self.success, strict=True):
            if step > budget:
                break
            found = value
        return found


@dataclass(frozen=True)
class CurvePoint:
    step: int
    mean: float
    low: float
    high: float
    seeds: int


def read_run(task: str, method: str, seed: int, run_dir: RunDir) -> RunRecord | None:
    """A finished run's evaluations (one per step: a repeated step keeps its last row, as a run
    resumed after its final checkpoint evaluates that step again); None if it has not finished."""
    if not run_dir.result.exists():
        return None
    result = run_dir.read_json(run_dir.result)
    rows = [r for r in run_dir.read_metrics() if "success_rate" in r and "step" in r]
    by_step = {int(r["step"]): r for r in rows}
    steps = sorted(by_step)
    sps = rows[-1].get("sps") if rows else None
    if sps is None and result.get("wall_s"):
        sps = float(result["steps"]) / float(result["wall_s"])
    return RunRecord(
        task=task,
        method=method,
        seed=seed,
        steps=steps,
        success=[by_step[s]["success_rate"] for s in steps],
        llm_only=float(result["llm_only_success"]),
        sps=sps,
    )


def collect(spec: BenchSpec, bench: BenchDir) -> list[RunRecord]:
    """The finished runs of the benchmark, in the order of the spec (task, method, seed)."""
    records = []
    for task in spec.tasks:
        for method in spec.trained_methods:
            for seed in range(spec.seeds):
                path = bench.run(task, method.label, seed)
                record = read_run(task, method.label, seed, RunDir(path))
                if record is not None:
                    records.append(record)
    return records


def mean_curve(records: Sequence[RunRecord]) -> list[CurvePoint]:
    """Mean, min and max over seeds at every evaluation step of any of them."""
    points = []
    for step in sorted({s for r in records for s in r.steps}):
        values = [
            v
            for r in records
            if r.steps and step <= r.steps[-1]
            if (v := r.value_at(step)) is not None
        ]
        if values:
            points.append(
                CurvePoint(step, statistics.fmean(values), min(values), max(values), len(values))
            )
    return points


def steps_to(records: Sequence[RunRecord], threshold: float = THRESHOLD) -> int | None:
    """The first evaluation step at which the mean over seeds reaches ``threshold``."""
    return next((p.step for p in mean_curve(records) if p.mean >= threshold), None)


def success_at(records: Sequence[RunRecord], budget: int, slack: int = 0) -> float | None:
    """Mean over seeds of each seed's success at the last evaluation at or before the budget."""
    values = [v for r in records if (v := r.value_at(budget + slack)) is not None]
    return statistics.fmean(values) if values else None


def llm_only(records: Sequence[RunRecord]) -> float | None:
    """The LLM-only success: per seed (every method's run measures the same base policy), then
    the mean over seeds."""
    per_seed: dict[int, list[float]] = {}
    for r in records:
        per_seed.setdefault(r.seed, []).append(r.llm_only)
    return statistics.fmean(statistics.fmean(v) for v in per_seed.values()) if per_seed else None


def budgets(steps: int) -> list[int]:
    return [round(steps * fraction) for fraction in BUDGETS]


def curves_csv(records: Sequence[RunRecord]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CURVE_COLUMNS)
    for r in records:
        for step, value in zip(r.steps, r.success, strict=True):
            writer.writerow([r.task, r.method, r.seed, step, f"{value:.6g}"])
    return out.getvalue()


def _cell(value: float | None, digits: int = 2) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def table_markdown(spec: BenchSpec, records: Sequence[RunRecord]) -> str:
    """Per task, one row per method: success at the budgets, steps to the threshold, LLM-only,
    throughput; a method with unfinished seeds says how many of them have finished."""
    rlpd = any(m.method == "rlpd" for m in spec.method_specs)
    lines = [
        "# Sample efficiency (Fig. 3(a))",
        "",
        f"Evaluation success rate, mean over seeds 0-{spec.seeds - 1}, at fixed env-step budgets "
        "(each seed's last evaluation at or before the budget); "
        f'"steps to {THRESHOLD:g}": the first evaluation at which the mean over seeds reaches '
        f"{THRESHOLD:g}. Episodes per evaluation: {spec.eval_episodes} "
        f"({spec.final_eval_episodes} at the end of a run and for the LLM-only figure), "
        f"{spec.num_envs} envs per run"
        + (f", RLPD update-to-data ratio {spec.rlpd_utd:g}. " if rlpd else ". ")
        + "env steps/s: each run's own throughput, evaluations included.",
    ]
    for task in spec.tasks:
        steps = spec.steps[task]
        marks = budgets(steps)
        head = [f"{b} ({f:.0%})" for b, f in zip(marks, BUDGETS, strict=True)]
        lines += [
            "",
            f"## {task} ({steps} env steps, evaluated every {spec.eval_every[task]})",
            "",
            "| method | seeds | " + " | ".join(head) + f" | steps to {THRESHOLD:g} | env steps/s |",
            "|---|---|" + "---|" * len(head) + "---|---|",
        ]
        task_records = [r for r in records if r.task == task]
        for method in spec.method_specs:
            if not method.trained:
                value = _cell(llm_only(task_records))
                seeds = len({r.seed for r in task_records})
                cells = [value] * len(marks) + ["—", "—"]
                lines.append(f"| {LLM_ONLY} | {seeds} | " + " | ".join(cells) + " |")
                continue
            mine = [r for r in task_records if r.method == method.label]
            seeds_cell = str(len(mine)) if len(mine) == spec.seeds else f"{len(mine)}/{spec.seeds}"
            cells = [_cell(success_at(mine, b, spec.num_envs - 1)) for b in marks]
            reached = steps_to(mine)
            if not mine:
                cells.append("—")
            else:
                cells.append("not reached" if reached is None else str(reached))
            rates = [r.sps for r in mine if r.sps is not None]
            cells.append(_cell(statistics.fmean(rates) if rates else None, 0))
            lines.append(f"| {method.label} | {seeds_cell} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_report(spec: BenchSpec, bench: BenchDir) -> list[RunRecord]:
    """Regenerate ``curves.csv``, ``table.md`` and the figure from the run directories
    (atomically: a reader never sees half a file); returns the finished runs."""
    from lgrl.bench.plot import plot_sample_efficiency

    records = collect(spec, bench)
    atomic_write_text(bench.curves, curves_csv(records))
    atomic_write_text(bench.table, table_markdown(spec, records))
    plot_sample_efficiency(spec, records, bench.plot)
    return records
