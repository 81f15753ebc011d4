"""Running a benchmark: RLPD's demonstrations, then every (task, method, seed) in order.

Runs train one after another in this process with the ordinary trainer (each builds and closes its
own simulator workers), so a benchmark is as resumable as a single ``lgrl train``: a run with
``result.json`` is finished and skipped, a run with a checkpoint is resumed from it with the config
it started with, anything else starts (over). Killing the benchmark and re-running the same
command therefore continues where it stopped, losing at most one checkpoint interval. Starting
the same command in a second process runs a second run at once: each run is claimed
(``lgrl.bench.claim``) by the process training it, and the others pass over it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

from lgrl.bench.claim import claim
from lgrl.bench.executors import Job, LocalExecutor, RayExecutor, State, run_state, say
from lgrl.bench.layout import BenchDir
from lgrl.bench.spec import NO_PLAN, BenchSpec, MethodSpec, keeping_experience, train_config
from lgrl.train.config import TrainConfig
from lgrl.train.rundir import RunDir


@dataclass(frozen=True)
class PlannedRun:
    task: str
    plan_set: str
    method: MethodSpec
    seed: int
    path: Path

    @property
    def state(self) -> State:
        return run_state(RunDir(self.path))


def planned_runs(spec: BenchSpec, bench: BenchDir) -> list[PlannedRun]:
    """Every trained run, in the order of :meth:`BenchSpec.runs`."""
    return [
        PlannedRun(task, plan_set, method, seed, bench.run(task, plan_set, method.label, seed))
        for task, plan_set, method, seed in spec.runs()
    ]


def make_demos(task: str, n: int, path: Path, fits: int) -> Path:
    """RLPD's demonstrations for ``task``, made with ``lgrl.demos`` from seeds 0, 1, ..., each
    within the benchmark's ``fits``-step episode, and written atomically (an interrupted
    generation leaves no file and is redone)."""
    from tqdm import tqdm

    from lgrl.demos.generate import Attempt, DemoGenerationError, generate_demos, solver_for
    from lgrl.demos.storage import save_demos

    solver_for(task)  # a one-line error for a task without a motion-planning solution
    with tqdm(total=n, desc=f"{task} demos", unit="demo", dynamic_ncols=True) as bar:

        def progress(attempt: Attempt) -> None:
            bar.update(attempt.outcome == "kept")

        result = generate_demos(task, n, seed=0, on_attempt=progress, fits=fits)
    if result.demos is None or result.kept < n:
        raise DemoGenerationError(
            f"kept {result.kept} of {n} demos of {task} within {fits} steps in "
            f"{result.attempted} attempts ({result.failures}); raise --episode-steps {task}=N, "
            f"or make them with `lgrl demos {task} --n {n} --max-steps {fits} --max-attempts M "
            f"--out {path}`"
        )
    return save_demos(path, result.demos)


def ensure_demos(spec: BenchSpec, bench: BenchDir) -> dict[tuple[str, int], Path]:
    """The demo file of every (task, count) RLPD needs, made where absent, before any training
    (so a task without demos fails in minutes, not after hours of other runs)."""
    files: dict[tuple[str, int], Path] = {}
    for task in spec.tasks:
        for method in spec.trained_methods:
            if method.demos is None or (task, method.demos) in files:
                continue
            path = bench.demos(task, method.demos)
            with claim(path, wait=True):  # a second process waits, then reuses
                if not path.exists():
                    say(f"making {method.demos} demos of {task} for {method.label}: {path}")
                    make_demos(task, method.demos, path, spec.horizon(task))
            files[task, method.demos] = path
    return files


def _plans(plan_set: str) -> str:
    return "without a plan" if plan_set == NO_PLAN else f"{plan_set} plans"


def train_run(config: TrainConfig, run_dir: RunDir, resume: bool) -> None:
    """One run with the trainer (the benchmark's only access to training; tests replace it).
    A run folder without a checkpoint is the benchmark's own and starts over (``overwrite``):
    what a start killed before its first checkpoint left there is removed first."""
    from lgrl.train.trainer import Trainer

    Trainer(config, run_dir, resume=resume, overwrite=True).run()


def _train_job(config: TrainConfig, path: Path, resume: bool) -> None:
    """A job's work: start ``config`` in ``path``, or resume it with the config it started with
    and this invocation's learner threads (how it runs, not what it learns)."""
    from lgrl.train.config import config_from_dict

    run_dir = RunDir(path)
    if resume:
        # A run started before benchmarks kept their experience keeps it from this resume on.
        recorded = keeping_experience(config_from_dict(run_dir.read_json(run_dir.config)))
        config = replace(recorded, torch_threads=config.torch_threads)
    train_run(config, run_dir, resume)


def bench_jobs(
    spec: BenchSpec, bench: BenchDir, task_modules: Sequence[str] = (), learner_threads: int = 1
) -> list[Job]:
    """Every planned run as a :class:`~lgrl.bench.executors.Job` (RLPD's demos made first), its
    learner on ``learner_threads`` torch threads."""
    demos = ensure_demos(spec, bench)
    jobs = []
    for run in planned_runs(spec, bench):
        demo_file = demos.get((run.task, run.method.demos or 0))
        config = train_config(
            spec,
            run.task,
            run.method,
            run.seed,
            run.plan_set,
            demo_file,
            task_modules,
            torch_threads=learner_threads,
            plan_file=spec.plan_file(bench.root, run.task, run.plan_set),
        )
        label = f"{run.task} {_plans(run.plan_set)} {run.method.label} seed {run.seed}"
        # A CPU run occupies its env workers (one per env, the learner in the first one's
        # core) or its learner's threads, whichever is more; a GPU run one process and a GPU.
        gpu = spec.backend == "gpu"
        cpus = 1.0 if gpu else float(max(1, spec.num_envs, learner_threads))
        jobs.append(Job(label, run.path, partial(_train_job, config, run.path), cpus, float(gpu)))
    return jobs


def run_bench(
    spec: BenchSpec,
    bench: BenchDir,
    task_modules: Sequence[str] = (),
    after_run: Callable[[], object] | None = None,
    executor: LocalExecutor | RayExecutor | None = None,
    learner_threads: int = 1,
) -> dict[State, int]:
    """Every planned run, skipping finished ones and resuming checkpointed ones, on ``executor``
    (default: this process), each learner on ``learner_threads`` torch threads; ``after_run`` is
    called after each run that trained (the CLI refreshes the report there). Returns how many
    runs were in each state when reached."""
    from lgrl import provenance

    provenance.process_commit()  # the code this process loaded, for every run it trains
    jobs = bench_jobs(spec, bench, task_modules, learner_threads)
    return (executor or LocalExecutor()).run(jobs, after_run)
