"""The benchmark's numbers as plain data: finished runs, curves over seeds, the table's cells.

Only finished runs (with ``result.json``) count: a run still training would pull the late
evaluation points of its method's mean towards fewer seeds. Everything is recomputed from the
files each time, so the report of a resumed or half-finished benchmark is the same as if it had run
in one go. Nothing here draws or writes (:mod:`lgrl.bench.report` does).

How the table reads a curve:

- **success at a budget** (25/50/75/100 % of the task's steps): per seed, the last evaluation at or
  before the budget, then the mean over seeds with its 95 % confidence interval (Student's t over
  seeds; none with one seed). "At or before" allows one batch of env steps (``num_envs - 1``) past
  the budget, because the trainer's counter moves ``num_envs`` at a time.
- **steps to 0.2 / 0.5 / 0.8**: the first evaluation point at which the mean over seeds reaches it.
- **best**: the highest mean over seeds at any evaluation point.
- **mean over seeds** at a step: each seed's last evaluation at or before it.
- **LLM-only**: the base policy's success every run measures before training (``result.json``'s
  ``llm_only_success``), per seed and then over seeds, per plan set.
- **env steps/s**: the trainer's own throughput (the ``sps`` of the final row of ``metrics.csv``).
"""

from __future__ import annotations

import csv
import io
import math
import statistics
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from lgrl.algorithms import ALGORITHMS, get_algorithm
from lgrl.bench.layout import BenchDir
from lgrl.bench.spec import NO_PLAN, BenchSpec
from lgrl.train.rundir import RunDir, RunDirError

#: Budgets of the table's success columns, as fractions of the task's steps.
BUDGETS = (0.25, 0.5, 0.75, 1.0)
#: The success rates whose first crossing the table reports.
THRESHOLDS = (0.2, 0.5, 0.8)
CURVE_COLUMNS = ("task", "plan_set", "method", "seed", "step", "success_rate")


#: A figure panel and a table: task, plan set and episode length (runs of one length only).
Panel = tuple[str, str, int | None]


@dataclass(frozen=True)
class RunRecord:
    """What the report needs of one finished run (also what a recorded row holds)."""

    task: str
    plan_set: str
    method: str
    seed: int
    #: The run's budget in env steps.
    budget: int
    steps: list[int]
    success: list[float]
    llm_only: float
    sps: float | None
    #: The commit that started the run (``provenance.json``), None when unknown.
    commit: str | None = None
    #: Control steps per episode, training and evaluation (None: a row from before it was
    #: recorded).
    episode_steps: int | None = None
    #: Times the run was resumed from a checkpoint (:func:`count_resumes`).
    resumes: int | None = None
    #: Of those, the resumes whose checkpoint held no replay buffer (or PPO rollout): the run
    #: then collected its experience afresh, so its curve is not quite that of the run left alone.
    resumes_without_buffer: int | None = None
    #: The other commits it was resumed under, in order (a run trained by more than one version
    #: of the code says so; None: a row from before it was recorded).
    resume_commits: list[str] | None = None

    @property
    def all_commits(self) -> list[str]:
        """Every commit that trained part of the run, the starting one first."""
        return [c for c in (self.commit, *(self.resume_commits or [])) if c]

    @property
    def panel(self) -> Panel:
        return (self.task, self.plan_set, self.episode_steps)

    def value_at(self, budget: int) -> float | None:
        """Success at the last evaluation at or before ``budget`` (None before the first)."""
        found = None
        for step, value in zip(self.steps, self.success, strict=True):
            if step > budget:
                break
            found = value
        return found

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Any) -> RunRecord:
        """A recorded row, checked: TypeError or ValueError naming what is wrong."""
        if not isinstance(data, dict):
            raise TypeError(f"a row is a JSON object, not {type(data).__name__}")
        record = cls(**data)
        problem = record.problem()
        if problem is not None:
            raise ValueError(problem)
        return record

    def problem(self) -> str | None:
        """What makes this record impossible (a row edited or damaged by hand), or None: the
        report would otherwise crash on it or print a mean outside its own interval."""
        fields: tuple[tuple[str, object], ...] = (
            ("task", self.task), ("plan_set", self.plan_set), ("method", self.method),
        )  # fmt: skip
        for name, text in fields:
            if not isinstance(text, str):
                return f"{name} is {text!r}, not text"
        for name, number in (("seed", self.seed), ("budget", self.budget)):
            if not _is_whole(number):
                return f"{name} is {number!r}, not a whole number"
        if not isinstance(self.steps, list) or not all(_is_whole(s) for s in self.steps):
            return "steps is not a list of whole numbers"
        if not isinstance(self.success, list) or len(self.success) != len(self.steps):
            return "success is not a list as long as steps"
        for rate in (*self.success, self.llm_only):
            if not _is_rate(rate):
                return f"a success rate is {rate!r}, not a number in [0, 1]"
        if self.sps is not None and not (_is_number(self.sps) and 0 <= self.sps < math.inf):
            return f"sps is {self.sps!r}, not a finite number >= 0"
        return None


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_whole(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_rate(value: object) -> bool:
    return _is_number(value) and 0.0 <= value <= 1.0  # type: ignore[operator]  # NaN: False


@dataclass(frozen=True)
class CurvePoint:
    step: int
    mean: float
    #: The 95 % confidence interval of the mean over seeds, clipped to [0, 1] (the mean itself
    #: with one seed).
    low: float
    high: float
    seeds: int


def read_run(task: str, plan_set: str, method: str, seed: int, run_dir: RunDir) -> RunRecord | None:
    """A finished run's evaluations (one per step: a repeated step keeps its last row, as a run
    resumed after its final checkpoint evaluates that step again); None if it has not finished."""
    if not run_dir.result.exists():
        return None
    try:
        record = _run_record(task, plan_set, method, seed, run_dir)
        problem = record.problem()
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        problem = f"{type(err).__name__}: {err}"
    if problem is not None:
        raise RunDirError(f"{run_dir.root} holds a damaged result ({problem}); re-run training")
    return record


def _run_record(task: str, plan_set: str, method: str, seed: int, run_dir: RunDir) -> RunRecord:
    result = run_dir.read_json(run_dir.result)
    rows = [r for r in run_dir.read_metrics() if "success_rate" in r and "step" in r]
    by_step = {int(r["step"]): r for r in rows}
    steps = sorted(by_step)
    sps = rows[-1].get("sps") if rows else None
    if sps is None and result.get("wall_s"):
        sps = float(result["steps"]) / float(result["wall_s"])
    starts = run_dir.read_json(run_dir.provenance) if run_dir.provenance.exists() else []
    config = run_dir.read_json(run_dir.config) if run_dir.config.exists() else {}
    resumes, without_buffer = count_resumes(starts, config) if starts else (None, None)
    return RunRecord(
        task=task,
        plan_set=plan_set,
        method=method,
        seed=seed,
        budget=int(config.get("total_steps", result["steps"])),
        steps=steps,
        success=[by_step[s]["success_rate"] for s in steps],
        llm_only=float(result["llm_only_success"]),
        sps=sps,
        commit=starts[0].get("git_commit") if starts else None,
        episode_steps=config.get("episode_steps"),
        resumes=resumes,
        resumes_without_buffer=without_buffer,
        resume_commits=resume_commits(starts) if starts else None,
    )


def resume_commits(starts: Sequence[dict[str, Any]]) -> list[str]:
    """The commits of a run's resumes other than the one that started it, each once, in order."""
    found: list[str] = []
    for start in starts[1:]:
        commit = start.get("git_commit")
        if commit and commit != starts[0].get("git_commit") and commit not in found:
            found.append(commit)
    return found


def count_resumes(starts: Sequence[dict[str, Any]], config: dict[str, Any]) -> tuple[int, int]:
    """(resumes, resumes without the stored experience) from a run's provenance records.

    A record says whether its start resumed and whether the checkpoint gave the experience back
    (:meth:`lgrl.train.rundir.RunDir.record_provenance`). Records from before that was written
    count every start after the first as a resume, without experience when the run is off-policy
    and its config did not save the buffer (a start over after a kill before the first
    checkpoint is then counted too)."""
    resumes = without = 0
    algo = config.get("algo")
    off_policy = algo in ALGORITHMS and get_algorithm(algo).off_policy
    for index, record in enumerate(starts):
        if "resume" in record:
            resumed = bool(record["resume"])
            lost = resumed and not record.get("experience_restored", False)
        else:
            resumed = index > 0
            lost = resumed and off_policy and not config.get("save_buffer", False)
        resumes += resumed
        without += lost
    return resumes, without


def collect(spec: BenchSpec, bench: BenchDir) -> list[RunRecord]:
    """The finished runs of the benchmark, in the order of the spec."""
    records = []
    for task, plan_set, method, seed in spec.runs():
        path = bench.run(task, plan_set, method.label, seed)
        record = read_run(task, plan_set, method.label, seed, RunDir(path))
        if record is not None:
            records.append(record)
    return records


def t_quantile_975(df: int) -> float:
    """Student's t 97.5 % quantile with ``df`` degrees of freedom (a two-sided 95 % interval)."""
    from scipy.stats import t

    return float(t.ppf(0.975, df))


def mean_interval(
    values: Sequence[float], bounds: tuple[float, float] = (0.0, 1.0)
) -> tuple[float, float, float]:
    """Mean and its 95 % t-interval over seeds, clipped to ``bounds`` (a success rate's by
    default); one value: no width."""
    mean = statistics.fmean(values)
    if len(values) < 2:
        return mean, mean, mean
    half = t_quantile_975(len(values) - 1) * statistics.stdev(values) / math.sqrt(len(values))
    return mean, max(bounds[0], mean - half), min(bounds[1], mean + half)


def mean_curve(records: Sequence[RunRecord]) -> list[CurvePoint]:
    """Mean and 95 % interval over seeds at every evaluation step of any of them."""
    points = []
    for step in sorted({s for r in records for s in r.steps}):
        values = [
            v
            for r in records
            if r.steps and step <= r.steps[-1]
            if (v := r.value_at(step)) is not None
        ]
        if values:
            mean, low, high = mean_interval(values)
            points.append(CurvePoint(step, mean, low, high, len(values)))
    return points


def steps_to(records: Sequence[RunRecord], threshold: float) -> int | None:
    """The first evaluation step at which the mean over seeds reaches ``threshold``."""
    return next((p.step for p in mean_curve(records) if p.mean >= threshold), None)


def best_success(records: Sequence[RunRecord]) -> float | None:
    return max((p.mean for p in mean_curve(records)), default=None)


def success_at(
    records: Sequence[RunRecord], budget: int, slack: int = 0
) -> tuple[float, float, float] | None:
    """Mean over seeds (with its 95 % interval) of each seed's success at the last evaluation at
    or before the budget."""
    values = [v for r in records if (v := r.value_at(budget + slack)) is not None]
    return mean_interval(values) if values else None


def llm_only(records: Sequence[RunRecord]) -> float | None:
    """The LLM-only success: per seed (every plan-using run measures the same base policy), then
    the mean over seeds; None without a plan-using run."""
    per_seed: dict[int, list[float]] = {}
    for r in records:
        if r.plan_set == NO_PLAN:  # a baseline's run measured some plan, not the panel's
            continue
        per_seed.setdefault(r.seed, []).append(r.llm_only)
    return statistics.fmean(statistics.fmean(v) for v in per_seed.values()) if per_seed else None


def gain_over_llm_only(
    records: Sequence[RunRecord], budget: int, slack: int = 0
) -> tuple[float, float, float] | None:
    """A plan-using method's gain over LLM-only at the budget: per seed, its success there minus
    the LLM-only success that run measured on the same evaluation episodes (same reset seeds,
    same draws over alternatives), then the mean over seeds with its 95 % interval. None for a
    method that uses no plan (its run's LLM-only is some other plan's) or with no evaluation."""
    gains = [
        value - r.llm_only
        for r in records
        if r.plan_set != NO_PLAN
        if (value := r.value_at(budget + slack)) is not None
    ]
    return mean_interval(gains, bounds=(-1.0, 1.0)) if gains else None


def budgets(steps: int) -> list[int]:
    return [round(steps * fraction) for fraction in BUDGETS]


def curves_csv(records: Sequence[RunRecord]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CURVE_COLUMNS)
    for r in records:
        for step, value in zip(r.steps, r.success, strict=True):
            writer.writerow([r.task, r.plan_set, r.method, r.seed, step, f"{value:.6g}"])
    return out.getvalue()


def groups(records: Sequence[RunRecord]) -> dict[Panel, dict[str, list[RunRecord]]]:
    """Records by panel (task, plan set, episode length), then by method, in the order first
    seen. A run that used no plan joins every plan set's panel of its task and episode length
    (alone, a panel of its own); runs of other lengths never share a panel."""
    out: dict[Panel, dict[str, list[RunRecord]]] = {}
    for r in records:
        if r.plan_set != NO_PLAN:
            out.setdefault(r.panel, {}).setdefault(r.method, []).append(r)
    for r in records:
        if r.plan_set == NO_PLAN:
            shared = [k for k in out if k[0] == r.task and k[2] == r.episode_steps]
            for key in shared or [r.panel]:
                out.setdefault(key, {}).setdefault(r.method, []).append(r)
    return out


def panel_title(panel: Panel) -> str:
    task, plan_set, horizon = panel
    plans = "no plan" if plan_set == NO_PLAN else f"{plan_set} plans"
    return f"{task}, {plans}" + (f", {horizon}-step episodes" if horizon else "")


def summary(
    records: Sequence[RunRecord], current_code: str | None = None, slack: int = 0
) -> list[dict[str, Any]]:
    """One row per (task, plan set, method): what ``lgrl bench report --json`` prints and the
    table shows. ``older_code`` lists the seeds whose run was made by other library code than
    ``current_code`` (a tree hash, :func:`lgrl.provenance.code_tree`; a run with no recorded
    commit cannot be checked and is listed under ``commits`` as unknown); None: not checked."""
    from lgrl.provenance import code_tree

    rows = []
    for (task, plan_set, horizon), by_method in groups(records).items():
        everyone = [r for rs in by_method.values() for r in rs]
        base = llm_only(everyone)
        # One budget per panel: the trainer's counter may overshoot by a batch (``slack``).
        budget = min(r.budget for r in everyone)
        for method, mine in by_method.items():
            cells = {}
            for mark in budgets(budget):
                value = success_at(mine, mark, slack)
                cells[str(mark)] = (
                    None
                    if value is None
                    else dict(zip(("mean", "low", "high"), value, strict=True))
                )
            refilled = [r.seed for r in mine if r.resumes_without_buffer]
            older = None
            if current_code is not None:
                older = [
                    r.seed for r in mine if any(code_tree(c) != current_code for c in r.all_commits)
                ]
            rows.append(
                {
                    "task": task,
                    "plan_set": plan_set,
                    "episode_steps": horizon,
                    "method": method,
                    "seeds": sorted(r.seed for r in mine),
                    "budget": budget,
                    "success": cells,
                    "best": best_success(mine),
                    "steps_to": {f"{t:g}": steps_to(mine, t) for t in THRESHOLDS},
                    "llm_only": base,
                    "gain": None
                    if (gain := gain_over_llm_only(mine, budget, slack)) is None
                    else dict(zip(("mean", "low", "high"), gain, strict=True)),
                    "sps": statistics.fmean(s) if (s := [r.sps for r in mine if r.sps]) else None,
                    "commits": sorted(
                        {c for r in mine for c in r.all_commits}
                        | {"unknown" for r in mine if not r.commit}
                    ),
                    "older_code": older,
                    "resumed_without_buffer": sorted(refilled),
                }
            )
    return rows


def _cell(value: float | None, digits: int = 2) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def _interval_cell(cell: dict[str, float] | None) -> str:
    if cell is None:
        return "—"
    if cell["low"] == cell["high"]:
        return _cell(cell["mean"])
    return f"{cell['mean']:.2f} [{cell['low']:.2f}, {cell['high']:.2f}]"


def _gain_cell(cell: dict[str, float] | None) -> str:
    if cell is None:
        return "—"
    if cell["low"] == cell["high"]:
        return f"{cell['mean']:+.2f}"
    return f"{cell['mean']:+.2f} [{cell['low']:+.2f}, {cell['high']:+.2f}]"


def table_markdown(
    rows: Sequence[dict[str, Any]], preamble: str = "", title: str = "Sample efficiency (Fig. 3(a))"
) -> str:
    """Per task and plan set, one row per method (and the LLM-only line): success at the
    budgets with 95 % intervals, the best, env steps to each threshold, seeds, env steps/s."""
    lines = [
        f"# {title}",
        "",
        "Evaluation success rate, mean over seeds [95 % t-interval] at fixed env-step budgets "
        "(each seed's last evaluation at or before the budget); best: the highest mean at any "
        "evaluation; gain over LLM-only: per seed, the success at the whole budget minus the "
        "LLM-only success on the same evaluation episodes, mean over seeds [95 % t-interval] "
        "(plan-using methods only); steps to X: the first evaluation at which the mean reaches "
        "X. A method "
        "marked * has seeds made by other training code than this checkout's (listed); one "
        "marked † has seeds resumed from a checkpoint without their stored experience (replay "
        "buffer or part-collected rollout; listed)." + (f" {preamble}" if preamble else ""),
    ]
    by_group: dict[Panel, list[dict[str, Any]]] = {}
    for row in rows:
        by_group.setdefault((row["task"], row["plan_set"], row["episode_steps"]), []).append(row)
    for panel, mine in by_group.items():
        marks = list(mine[0]["success"])
        heads = [f"{m}" for m in marks] + ["best", "gain over LLM-only"]
        heads += [f"steps to {t:g}" for t in THRESHOLDS]
        lines += [
            "",
            f"## {panel_title(panel)} ({mine[0]['budget']} env steps)",
            "",
            "| method | seeds | " + " | ".join(heads) + " | env steps/s |",
            "|---|---|" + "---|" * len(heads) + "---|",
        ]
        base = _cell(mine[0]["llm_only"])
        llm_cells = [base] * (len(marks) + 1) + ["—"] * (len(THRESHOLDS) + 2)
        lines.append("| llm-only | — | " + " | ".join(llm_cells) + " |")
        for row in mine:
            older = row["older_code"] or []
            refilled = row.get("resumed_without_buffer") or []
            name = row["method"] + (f" * (seeds {', '.join(map(str, older))})" if older else "")
            name += f" † (seeds {', '.join(map(str, refilled))})" if refilled else ""
            cells = [_interval_cell(row["success"].get(m)) for m in marks]
            cells.append(_cell(row["best"]))
            cells.append(_gain_cell(row["gain"]))
            cells += [
                "not reached" if (s := row["steps_to"][f"{t:g}"]) is None else str(s)
                for t in THRESHOLDS
            ]
            cells.append(_cell(row["sps"], 0))
            seeds = ",".join(map(str, row["seeds"]))
            lines.append(f"| {name} | {seeds} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
