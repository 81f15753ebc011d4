"""The benchmark's report: ``curves.csv``, ``table.md``, the figure and the recorded rows.

Above :mod:`lgrl.bench.results` (the numbers) and :mod:`lgrl.bench.plot` (the figure), which know
nothing of each other. A recorded row is one finished run as a JSON file
(``ROWS/TASK/PLANSET/METHOD/sSEED.json``: its evaluations, LLM-only figure, throughput and the
commit that made it), small enough to commit (``benchmarks/results/fig3/``), so the figure and the
table in the docs are rebuilt from the rows alone: ``lgrl bench report ROWS``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from lgrl.bench.layout import BenchDir
from lgrl.bench.plot import plot_sample_efficiency
from lgrl.bench.results import Panel, RunRecord, collect, curves_csv, summary, table_markdown
from lgrl.bench.spec import NO_PLAN, BenchSpec
from lgrl.errors import InvalidOptionError
from lgrl.fileio import OWN_FILE_LIMIT_CHARS, atomic_write_text, read_text_at_most
from lgrl.provenance import code_tree

ROW_SUFFIX = ".json"


def row_path(root: Path, record: RunRecord) -> Path:
    return root / record.task / record.plan_set / record.method / f"s{record.seed}{ROW_SUFFIX}"


def record_rows(records: Sequence[RunRecord], root: Path) -> None:
    """Write each finished run as a row under ``root`` (atomically; a row is rewritten only
    when its content changed)."""
    for record in records:
        path = row_path(root, record)
        text = json.dumps(record.to_dict(), indent=1) + "\n"
        data = text.encode("utf-8")
        # Read only a file of the row's own size: whatever is there, it is no bigger.
        same = path.is_file() and path.stat().st_size == len(data) and path.read_bytes() == data
        if not same:
            atomic_write_text(path, text)


def read_rows(root: Path) -> list[RunRecord]:
    """Every row under ``root``; a file that is not a row, or a second row of one run (a copied
    file: it would count one seed twice in the mean and its interval), is a one-line error
    naming it."""
    records = []
    where: dict[tuple[str, str, str, int], Path] = {}
    for path in sorted(root.glob(f"*/*/*/s*{ROW_SUFFIX}")):
        try:
            text = read_text_at_most(path, OWN_FILE_LIMIT_CHARS)
            record = RunRecord.from_dict(json.loads(text))
        except (OSError, UnicodeDecodeError, TypeError, ValueError) as err:  # JSON's too
            why = err.strerror if isinstance(err, OSError) and err.strerror else err
            raise InvalidOptionError(f"{path} is not a benchmark row ({why}); remove it") from None
        run = (record.task, record.plan_set, record.method, record.seed)
        if run in where:
            raise InvalidOptionError(
                f"{where[run]} and {path} are rows of one run ({record.task}, "
                f"{record.plan_set} plans, {record.method}, seed {record.seed}); remove the one "
                f"that is a copy (the run's own is {row_path(root, record)})"
            )
        where[run] = path
        records.append(record)
    return records


def write_report(spec: BenchSpec, bench: BenchDir, rows: Path | None = None) -> list[RunRecord]:
    """Regenerate ``curves.csv``, ``table.md`` and the figure from the run directories (and the
    rows under ``rows`` when given); returns the finished runs."""
    records = collect(spec, bench)
    if rows is not None:
        record_rows(records, rows)
    panels = spec_panels(spec)
    labels = {m.label: m.display for m in spec.trained_methods}
    atomic_write_text(bench.curves, curves_csv(records))
    rows_of_table = report_rows(records, spec.num_envs - 1)
    if spec.experiment == "plan-errors":
        from lgrl.bench.plan_error_plot import TABLE_TITLE, plot_plan_errors

        table = table_markdown(rows_of_table, _preamble(spec), TABLE_TITLE)
        plot_plan_errors(records, bench.root / "plan_errors.png")
    else:
        table = table_markdown(rows_of_table, _preamble(spec))
        plot_sample_efficiency(records, bench.plot, panels, labels)
    atomic_write_text(bench.table, table)
    return records


def spec_panels(spec: BenchSpec) -> list[Panel]:
    """The figure's panels: a task's plan sets (``none`` when no method uses a plan)."""
    uses_plan = any(m.uses_plan for m in spec.trained_methods)
    return [
        (t, p, spec.horizon(t))
        for t in spec.tasks
        for p in (spec.task_plan_sets(t) if uses_plan else [NO_PLAN])
    ]


def report_rows(records: Sequence[RunRecord], slack: int = 0) -> list[dict[str, Any]]:
    """The table's rows, each checked against the library code of this checkout."""
    return summary(records, current_code=code_tree(), slack=slack)


def _preamble(spec: BenchSpec) -> str:
    horizons = ", ".join(f"{t} {n} steps" for t, n in spec.episode_steps.items())
    return (
        f"Episodes per evaluation: {spec.eval_episodes} ({spec.final_eval_episodes} at the end of "
        f"a run); LLM-only: each run's measurement on its periodic evaluations' "
        f"{spec.eval_episodes} episodes; {spec.num_envs} envs per run; RLPD update-to-data ratio "
        f"{spec.rlpd_utd:g}; episode lengths: {horizons or 'each task profile'}."
    )


def load_records(path: Path) -> list[RunRecord]:
    """A benchmark folder's finished runs (it holds ``bench.json``) or a folder of rows."""
    bench = BenchDir(path)
    if bench.settings.exists():
        from lgrl.bench.spec import load_recorded

        return collect(load_recorded(bench), bench)
    if not path.is_dir():
        raise InvalidOptionError(f"{path} is neither a benchmark folder nor a folder of rows")
    return read_rows(path)
