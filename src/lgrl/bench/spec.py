"""What a sample-efficiency benchmark runs: method labels, validated settings, ``bench.json``.

Method labels are the benchmark's names for what Fig. 3(a) compares, read off
:data:`lgrl.train.methods.METHODS` rather than listed here, so a method added there is
benchmarkable at once: each method's plot label (``LGRL-{algo}``, ``{algo}-sparse``, ...) in lower
case, with every algorithm it trains with, gives ``lgrl-td3``, ``lgrl-sac``, ``td3-sparse``,
``sac-dense``, ``text2reward-td3``, ... RLPD is named by its demonstrations instead of its (only)
algorithm: ``rlpd-10`` is RLPD (SAC) on 10 demonstrations. ``llm-only`` trains nothing: it is the
LLM-only success every run measures anyway.

The settings are recorded in ``bench.json`` when a benchmark starts; re-running the same command
continues it, and a command with other settings is refused rather than mixing two experiments in
one figure.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import MISSING, dataclass
from pathlib import Path
from typing import Any, Literal, cast

from lgrl.bench.layout import BenchDir
from lgrl.errors import InvalidOptionError, UnknownTaskError
from lgrl.fileio import OWN_FILE_LIMIT_CHARS, atomic_write_text, read_text_at_most
from lgrl.planning.plan_sets import DEFAULT_PLAN_SET, PLAN_SETS
from lgrl.train.config import TrainConfig

LLM_ONLY = "llm-only"
#: The plan-set folder (and a row's ``plan_set``) of a method that uses no plan (every baseline):
#: it trains once per task and seed, and the report shows that run in each plan set's panel.
NO_PLAN = "none"
#: The experiment's default tasks and methods: the paper's Fig. 3(a).
DEFAULT_TASKS = ("PickCube-v1", "StackCube-v1")
DEFAULT_METHODS = (
    LLM_ONLY,
    "lgrl-td3",
    "td3-sparse",
    "td3-dense",
    "text2reward-td3",
    "rlpd-10",
    "rlpd-100",
)
#: Evaluations per run when ``--eval-every`` is not given: every tenth of the task's steps.
DEFAULT_EVALUATIONS = 10
EXPERIMENT = "sample-efficiency"
_ALGOS = ("td3", "ppo", "sac")


@dataclass(frozen=True)
class MethodSpec:
    """One benchmarked method: its label and what it trains as (nothing for ``llm-only``)."""

    label: str
    #: A name of ``lgrl.train.methods.METHODS``, or ``llm-only``.
    method: str
    algo: str | None = None
    #: RLPD's number of demonstrations.
    demos: int | None = None

    @property
    def trained(self) -> bool:
        return self.method != LLM_ONLY

    @property
    def uses_plan(self) -> bool:
        """LGRL's residual and LLM-only run the plan; a baseline's run is the same whatever the
        plan set (it measures LLM-only, with the default plan set, but the report ignores it)."""
        from lgrl.train.methods import get_method

        return not self.trained or get_method(self.method).residual

    @property
    def display(self) -> str:
        """The name plots use: the method's own label (``LGRL-TD3``), RLPD with its demos."""
        from lgrl.train.methods import get_method

        if not self.trained:
            return "LLM-only"
        label = get_method(self.method).run_label(self.algo or "")
        return f"{label} ({self.demos} demos)" if self.demos is not None else label


def _trained_labels() -> dict[str, tuple[str, str]]:
    """Label -> (method, algo) for every method but RLPD, from ``METHODS``."""
    from lgrl.train.methods import METHODS

    labels: dict[str, tuple[str, str]] = {}
    for method in METHODS.values():
        if method.needs_demos:  # named by its demonstrations instead: rlpd-N
            continue
        for algo in method.algos:
            labels[method.run_label(algo).lower()] = (method.name, algo)
    return labels


def valid_methods() -> list[str]:
    """Every label ``--methods`` accepts, for the error that lists them."""
    from lgrl.train.methods import METHODS

    with_demos = [f"{m.name}-N (N demonstrations)" for m in METHODS.values() if m.needs_demos]
    return [LLM_ONLY, *_trained_labels(), *with_demos]


def parse_method(text: str) -> MethodSpec:
    """A label as typed (any case; ``sparse-td3`` is read as ``td3-sparse``) -> its spec."""
    label = text.strip().lower()
    if label == LLM_ONLY:
        return MethodSpec(LLM_ONLY, LLM_ONLY)
    from lgrl.train.methods import METHODS

    head, _, tail = label.partition("-")
    demo_method = METHODS.get(head)
    if demo_method is not None and demo_method.needs_demos:
        if tail.isdigit() and int(tail) >= 1:
            n = int(tail)
            return MethodSpec(f"{head}-{n}", head, demo_method.algos[0], n)
        raise InvalidOptionError(
            f"method {text!r}: {head} is named by its number of demonstrations, e.g. {head}-10"
        )
    labels = _trained_labels()
    for candidate in (label, f"{tail}-{head}"):
        if candidate in labels:
            method, algo = labels[candidate]
            return MethodSpec(candidate, method, algo)
    raise InvalidOptionError(f"unknown method {text!r}; valid: {', '.join(valid_methods())}")


@dataclass(frozen=True)
class BenchSpec:
    """The settings of one benchmark: what ``bench.json`` records and re-runs must match."""

    tasks: list[str]
    #: Canonical labels, in the order given (the table's rows, the legend's entries).
    methods: list[str]
    #: Env steps per run, by task.
    steps: dict[str, int]
    #: Seeds of every trained method (the same list for each, so the episodes compare).
    seeds: list[int]
    #: Env steps between evaluations, by task.
    eval_every: dict[str, int]
    eval_episodes: int
    final_eval_episodes: int
    #: RLPD's update-to-data ratio, recorded as the number used (default
    #: ``lgrl.train.methods.RLPD_UTD``), so the report states it and a changed default cannot
    #: change a benchmark half-way.
    rlpd_utd: float
    num_envs: int
    #: Shipped plan sets every method runs with (``lgrl.planning.plan_sets``): each its own
    #: LLM-only line and curves.
    plan_sets: list[str] = dataclasses.field(default_factory=lambda: [DEFAULT_PLAN_SET])
    #: Control steps per episode by task, the same for every method of the figure (training and
    #: evaluation); a task not named keeps its profile's length.
    episode_steps: dict[str, int] = dataclasses.field(default_factory=dict)
    #: Each trained method's learner settings as its registration resolves them (the
    #: ``td3``/``ppo``/``sac`` section it trains with), recorded so that a method whose settings
    #: changed in the code is not mixed into a figure made with the old ones.
    method_settings: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    #: Simulator backend of every run: ``cpu`` (a worker process per env) or ``gpu``.
    backend: str = "cpu"
    #: Plans of the benchmark's own, by task: name -> plan file relative to the benchmark folder
    #: (``plan-errors``' derived plans). Each is a plan set of that task only, run like a shipped
    #: one by every method that uses a plan.
    plans: dict[str, dict[str, str]] = dataclasses.field(default_factory=dict)
    #: Which experiment the benchmark is (``bench.json`` records it; the report and figure
    #: follow it).
    experiment: str = EXPERIMENT

    def task_plan_sets(self, task: str) -> list[str]:
        """The plan sets ``task`` runs with: the shipped ones, then the benchmark's own."""
        return [*self.plan_sets, *self.plans.get(task, {})]

    def plan_file(self, root: Path, task: str, plan_set: str) -> Path | None:
        """The file of one of the benchmark's own plans under the folder ``root``; None for a
        shipped plan set."""
        name = self.plans.get(task, {}).get(plan_set)
        return None if name is None else root / name

    def horizon(self, task: str) -> int:
        """Control steps per episode of ``task`` in every run (its profile's when not set)."""
        if task in self.episode_steps:
            return self.episode_steps[task]
        from lgrl.envs.registry import get_adapter

        return get_adapter(task).profile().episode_steps

    @property
    def method_specs(self) -> list[MethodSpec]:
        return [parse_method(m) for m in self.methods]

    @property
    def trained_methods(self) -> list[MethodSpec]:
        return [m for m in self.method_specs if m.trained]

    def runs(self) -> list[tuple[str, str, MethodSpec, int]]:
        """Every trained (task, plan set, method, seed), task by task, plan set by plan set, then
        method by method, then seed by seed: a task's figure fills up before the next task
        starts, and a method using no plan runs once per task, under :data:`NO_PLAN`."""
        planned = [m for m in self.trained_methods if m.uses_plan]
        plan_free = [m for m in self.trained_methods if not m.uses_plan]
        runs = []
        for t in self.tasks:
            order = [(p, m) for p in self.task_plan_sets(t) for m in planned]
            order += [(NO_PLAN, m) for m in plan_free]
            runs += [(t, p, m, s) for p, m in order for s in self.seeds]
        return runs

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BenchSpec:
        fields = {f.name for f in dataclasses.fields(cls)}
        optional = {
            f.name
            for f in dataclasses.fields(cls)
            if f.default is not MISSING or f.default_factory is not MISSING
        }
        if not fields - optional <= set(data) <= fields:
            raise InvalidOptionError(
                f"bench.json settings have keys {sorted(data)}, expected {sorted(fields)}"
            )
        data = dict(data)
        if isinstance(data.get("seeds"), int):  # benchmarks before seed lists: seeds 0..K-1
            data["seeds"] = list(range(data["seeds"]))
        return cls(**data)


def _check_task(task: str) -> None:
    from lgrl.envs.registry import get_adapter

    try:
        get_adapter(task)
    except UnknownTaskError as err:
        raise InvalidOptionError(
            f"{err} (a task defined in a file needs --task-module FILE)"
        ) from None


def _at_least(name: str, value: float, low: float) -> None:
    if value < low:
        raise InvalidOptionError(f"{name} must be >= {low:g}, got {value:g}")


def parse_steps_per_task(
    items: Sequence[str], tasks: Sequence[str], option: str = "--steps-per-task"
) -> dict[str, int]:
    """``TASK=N`` items -> {task: N}, for tasks of the benchmark only."""
    steps: dict[str, int] = {}
    for item in items:
        task, sep, value = item.partition("=")
        if not sep or not value.strip().lstrip("-").isdigit():
            raise InvalidOptionError(f"{option} takes TASK=N, got {item!r}")
        if task not in tasks:
            raise InvalidOptionError(
                f"{option} names {task!r}, which is not in --tasks ({', '.join(tasks)})"
            )
        steps[task] = int(value)
        _at_least(f"{option} {task}", steps[task], 1)
    return steps


def build_spec(
    *,
    tasks: Sequence[str] | None,
    methods: Sequence[str] | None,
    steps: int | None,
    steps_per_task: Sequence[str] = (),
    seeds: Sequence[int] = (0,),
    eval_every: int | None = None,
    eval_episodes: int = 20,
    final_eval_episodes: int = 50,
    rlpd_utd: float | None = None,
    num_envs: int = 2,
    plan_sets: Sequence[str] = (DEFAULT_PLAN_SET,),
    episode_steps: Sequence[str] = (),
    backend: str = "cpu",
) -> BenchSpec:
    """Validated settings from the command line's values (None: the experiment's default)."""
    task_list = list(dict.fromkeys(tasks or DEFAULT_TASKS))
    for task in task_list:
        _check_task(task)
    specs = [parse_method(m) for m in (methods or DEFAULT_METHODS)]
    labels = list(dict.fromkeys(m.label for m in specs))
    if not any(m.trained for m in specs):
        raise InvalidOptionError(
            "llm-only is measured by the trained runs; add a trained method to --methods"
        )
    if steps is not None:
        _at_least("--steps", steps, 1)
    if backend not in ("cpu", "gpu"):
        raise InvalidOptionError(f"--backend must be cpu or gpu, got {backend!r}")
    seed_list = list(dict.fromkeys(seeds))
    if not seed_list or min(seed_list) < 0:
        raise InvalidOptionError(f"--seeds takes one or more seeds >= 0, got {list(seeds)}")
    plan_set_list = list(dict.fromkeys(plan_sets))
    for plan_set in plan_set_list:
        if plan_set not in PLAN_SETS:
            raise InvalidOptionError(
                f"unknown plan set {plan_set!r}; choose from {', '.join(PLAN_SETS)}"
            )
    _at_least("--eval-episodes", eval_episodes, 1)
    _at_least("--final-eval-episodes", final_eval_episodes, 1)
    _at_least("--num-envs", num_envs, 1)
    if eval_every is not None:
        _at_least("--eval-every", eval_every, 1)
    if rlpd_utd is not None and not 0 < rlpd_utd < math.inf:  # NaN too: bench.json is strict JSON
        raise InvalidOptionError(f"--utd must be a finite number > 0, got {rlpd_utd:g}")
    from lgrl.train.methods import RLPD_UTD

    per_task = parse_steps_per_task(steps_per_task, task_list)
    unbudgeted = [task for task in task_list if task not in per_task]
    if unbudgeted and steps is None:
        raise InvalidOptionError(
            f"no step budget for {' '.join(unbudgeted)}: give --steps N (every task) or "
            "--steps-per-task TASK=N for each (give only --out to continue a benchmark)"
        )
    per_task = {task: per_task.get(task, steps or 0) for task in task_list}
    _check_runs_can_start(task_list, plan_set_list, specs)
    horizons = parse_steps_per_task(episode_steps, task_list, "--episode-steps")
    utd = float(RLPD_UTD if rlpd_utd is None else rlpd_utd)
    settings = {m.label: resolved_settings(m, utd) for m in specs if m.trained}
    return BenchSpec(
        tasks=task_list,
        methods=labels,
        steps=per_task,
        seeds=seed_list,
        eval_every={
            task: eval_every or max(1, n // DEFAULT_EVALUATIONS) for task, n in per_task.items()
        },
        eval_episodes=eval_episodes,
        final_eval_episodes=final_eval_episodes,
        rlpd_utd=utd,
        num_envs=num_envs,
        plan_sets=plan_set_list,
        episode_steps=horizons,
        method_settings=settings,
        backend=backend,
    )


def _check_runs_can_start(
    tasks: Sequence[str], plan_sets: Sequence[str], methods: Sequence[MethodSpec]
) -> None:
    """Refuse, before ``bench.json`` is written, a benchmark whose runs would fail at their
    start: a task that a plan set has no plan for (every run measures its LLM-only line), or
    RLPD on a task without a motion-planning solution to make its demonstrations with."""
    from lgrl.planning.store import plan_source

    for task in tasks:
        for plan_set in plan_sets:
            plan_source(task, None, plan_set)
    if any(m.demos is not None for m in methods):
        from lgrl.demos.generate import solver_for

        for task in tasks:
            solver_for(task)


def resolved_settings(method: MethodSpec, rlpd_utd: float) -> dict[str, Any]:
    """The learner section a trained method's registration resolves to at the benchmark's RLPD
    UTD ratio (PickCube's profile, as the tasks' profiles change only the discount, which the
    runs' configs record)."""
    algo = cast(Literal["td3", "ppo", "sac"], method.algo)
    utd = rlpd_utd if method.demos is not None else None
    config = TrainConfig(method=method.method, algo=algo, utd_ratio=utd).resolved()
    section: dict[str, Any] = json.loads(json.dumps(dataclasses.asdict(config.algo_config())))
    section.pop("seed", None)
    return section


def load_recorded(bench: BenchDir) -> BenchSpec:
    """The settings ``bench.json`` recorded; a one-line error when there is none."""
    if not bench.settings.exists():
        raise InvalidOptionError(
            f"{bench.root} holds no benchmark ({bench.settings.name} is missing); "
            "start one with --tasks/--methods/--steps/--seeds"
        )
    try:
        data = json.loads(read_text_at_most(bench.settings, OWN_FILE_LIMIT_CHARS))
        return BenchSpec.from_dict(data["settings"])
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as err:  # JSON's too
        raise InvalidOptionError(
            f"{bench.settings} is corrupt ({type(err).__name__}); delete it to start over"
        ) from None


def _differences(recorded: BenchSpec, spec: BenchSpec) -> list[str]:
    """Each setting that differs; of a nested one (a method's learner settings), only the
    entries that do, so the message stays a line a user can read."""
    return _dict_differences(recorded.to_dict(), spec.to_dict(), "")


def _dict_differences(there: dict[str, Any], here: dict[str, Any], prefix: str) -> list[str]:
    found = []
    for key in dict.fromkeys([*there, *here]):
        old, new = there.get(key), here.get(key)
        if old == new:
            continue
        if isinstance(old, dict) and isinstance(new, dict):
            found += _dict_differences(old, new, f"{prefix}{key}.")
        else:
            found.append(f"{prefix}{key} {old} there, {new} now")
    return found


def check_recorded(bench: BenchDir, spec: BenchSpec) -> None:
    """Refuse settings other than the ones ``bench.json`` recorded: one figure, one experiment."""
    differences = _differences(load_recorded(bench), spec)
    if differences:
        raise InvalidOptionError(
            f"{bench.root} holds a benchmark with other settings ({'; '.join(differences)}); "
            "re-run it with its own options or choose another --out"
        )


def record_or_check(bench: BenchDir, spec: BenchSpec) -> None:
    """Write ``bench.json`` for a new benchmark; for an existing one, refuse other settings and
    an existing folder that is not a benchmark (its files would be mixed into the report).

    The write holds ``bench.json``'s lock: two drivers started together on one new folder (on a
    cluster, say) must not take each other's half-written ``bench.json`` for a stranger's files.
    A stranger's folder is refused before any lock file is put into it."""
    from lgrl.bench.claim import claim

    if not bench.settings.exists():
        _refuse_a_strangers_folder(bench)
    with claim(bench.settings, wait=True):
        if bench.settings.exists():
            check_recorded(bench, spec)
            return
        from lgrl import provenance

        started = provenance.collect()
        record = {"experiment": spec.experiment, "settings": spec.to_dict(), "started": started}
        atomic_write_text(bench.settings, json.dumps(record, indent=2, default=str) + "\n")


def _refuse_a_strangers_folder(bench: BenchDir) -> None:
    """A folder with files but neither ``bench.json`` nor its lock (a benchmark being started)."""
    lock = bench.settings.with_name(bench.settings.name + ".lock")
    if bench.root.exists() and not lock.exists() and any(bench.root.iterdir()):
        raise InvalidOptionError(
            f"--out {bench.root} exists and is not a benchmark folder (no bench.json); "
            "choose a new or empty folder"
        )


def train_config(
    spec: BenchSpec,
    task: str,
    method: MethodSpec,
    seed: int,
    plan_set: str = DEFAULT_PLAN_SET,
    demos: Path | None = None,
    task_modules: Sequence[str] = (),
    torch_threads: int = 1,
    plan_file: Path | None = None,
) -> TrainConfig:
    """The run's config: the benchmark's budget and evaluation schedule, a checkpoint at every
    evaluation (an interrupted run loses at most one interval), no video (the figure needs none),
    and its stored experience checkpointed too; its learner on ``torch_threads`` threads; the
    plan from ``plan_file`` for one of the benchmark's own plans (:meth:`BenchSpec.plan_file`)."""
    if not method.trained or method.algo not in _ALGOS:
        raise ValueError(f"{method.label} is not trained")
    if method.demos is not None and demos is None:
        raise ValueError(f"{method.label} needs its demonstrations file")
    every = spec.eval_every[task]
    return TrainConfig(
        task=task,
        method=method.method,
        algo=cast(Literal["td3", "ppo", "sac"], method.algo),
        total_steps=spec.steps[task],
        num_envs=spec.num_envs,
        seed=seed,
        plan=str(plan_file.resolve()) if plan_file is not None else None,
        plan_set=DEFAULT_PLAN_SET if plan_set == NO_PLAN or plan_file is not None else plan_set,
        episode_steps=spec.episode_steps.get(task),
        backend=cast(Literal["cpu", "gpu"], spec.backend),
        eval_every=every,
        eval_episodes=spec.eval_episodes,
        final_eval_episodes=spec.final_eval_episodes,
        checkpoint_every=every,
        video_episodes=0,
        utd_ratio=spec.rlpd_utd if method.demos is not None else None,
        demos=str(demos.resolve()) if demos is not None else None,
        task_modules=list(task_modules),
        save_buffer=True,  # a resume continues as the same run: see keeping_experience
        torch_threads=torch_threads,
    )


def keeping_experience(config: TrainConfig) -> TrainConfig:
    """``config`` with its replay buffer (or PPO's partial rollout) in every checkpoint. Without
    it a resumed off-policy run refills an empty buffer for ``learning_starts`` steps (uniform
    random actions for the from-scratch methods) before it updates again, and learns from that
    fresh data only: a killed and resumed run would not continue as the same run."""
    return dataclasses.replace(config, save_buffer=True)
