"""Where a benchmark's runs train: one after another in this process, or as Ray Tune trials.

A benchmark is a list of :class:`Job`: a run directory to fill and a picklable function that
fills it, resuming from the directory's own checkpoint when it has one. Both executors hold each
run's claim (:mod:`lgrl.bench.claim`) while it trains, so two drivers on one folder never train
a run twice, and both leave the same run directories, from which the report is written the same
way. Ray is imported only by :class:`RayExecutor`: the local path needs no Ray at all.

Ray Tune rather than a scheduler of our own: it places each trial on a node with the resources
it asks for (CPU workers, a GPU share), and restarts a trial whose process or node died
(``FailureConfig``); the restarted trial finds the run's last checkpoint and resumes from it.
"""

from __future__ import annotations

import logging
import os
import socket
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from lgrl.bench.claim import claim
from lgrl.errors import InvalidOptionError
from lgrl.train.rundir import RunDir

State = Literal["done", "resume", "start", "busy"]

#: What each state means in the progress lines.
WHAT: dict[State, str] = {
    "done": "finished, skipped",
    "resume": "resuming",
    "start": "starting",
    "busy": "training in another process, skipped",
}


def run_state(run_dir: RunDir) -> State:
    """Finished (``result.json``), resumable (a checkpoint) or to be started."""
    if run_dir.result.exists():
        return "done"
    if run_dir.checkpoint.exists():
        return "resume"
    return "start"


@dataclass(frozen=True)
class Job:
    """One run: ``work(resume)`` fills ``path`` (resuming from its checkpoint when ``resume``);
    ``cpus``/``gpus`` are what it occupies while it trains (Ray places it by them)."""

    label: str
    path: Path
    work: Callable[[bool], object]
    cpus: float = 1.0
    gpus: float = 0.0

    @property
    def state(self) -> State:
        return run_state(RunDir(self.path))


def say(line: str) -> None:
    """A line that does not break a tqdm bar (the trainer's) on stderr."""
    from tqdm import tqdm

    tqdm.write(line, file=sys.stderr)


def claim_and_run(job: Job) -> State:
    """Train ``job`` unless it is finished or another process holds it; the state it was in."""
    with claim(job.path) as mine:
        state: State = job.state if mine else "busy"  # read once claimed: it may be done now
        if state in ("start", "resume"):
            job.work(state == "resume")
        return state


class LocalExecutor:
    """Every job in this process, in order; ``after_run`` is called after each one that trained."""

    def run(
        self, jobs: Sequence[Job], after_run: Callable[[], object] | None = None
    ) -> dict[State, int]:
        counts: dict[State, int] = {"done": 0, "resume": 0, "start": 0, "busy": 0}
        for i, job in enumerate(jobs, start=1):
            with claim(job.path) as mine:
                state: State = job.state if mine else "busy"
                counts[state] += 1
                say(f"run {i}/{len(jobs)}: {job.label} ({WHAT[state]})")
                if state in ("done", "busy"):
                    continue
                job.work(state == "resume")
            if after_run is not None:
                after_run()
        return counts


@dataclass
class RayExecutor:
    """Each unfinished job as one Ray Tune trial on the cluster at ``address`` (None: a local
    cluster of this machine), with Ray's experiment state under ``storage`` (a path every node
    sees, or a URI Ray takes, e.g. ``s3://bucket/prefix``). A trial whose process or node dies is
    started again up to ``max_failures`` times, and resumes from the run's checkpoint; the run
    directories themselves must be on a file system every node mounts."""

    address: str | None = None
    storage: str | None = None
    max_failures: int = 3
    num_cpus: int | None = None  # of a local cluster (tests); ignored with an address

    def check(self, gpus_needed: bool) -> None:
        """One-line errors before anything is written: an address nothing answers at, a storage
        path that cannot be written, GPUs asked of a cluster that has none."""
        _require_ray()
        if self.address is not None:
            _check_reachable(self.address)
        if self.storage is not None and "://" not in self.storage:
            _check_writable(Path(self.storage))
        self._connect()
        if gpus_needed:
            import ray

            if ray.cluster_resources().get("GPU", 0.0) <= 0:
                raise InvalidOptionError(
                    "--backend gpu asks for GPUs, but the Ray cluster has none; add a GPU node "
                    "(`ray start --address ... --num-gpus N`) or use --backend cpu"
                )

    def _connect(self) -> None:
        import ray

        if ray.is_initialized():
            return
        try:
            if self.address is None:
                ray.init(
                    num_cpus=self.num_cpus,
                    include_dashboard=False,
                    log_to_driver=False,
                    logging_level=logging.ERROR,  # lgrl's own lines say what happens
                )
            else:
                ray.init(address=self.address, log_to_driver=False, logging_level=logging.ERROR)
        except (ConnectionError, RuntimeError, ValueError) as err:
            where = self.address or "a local cluster"
            raise InvalidOptionError(f"--executor ray: cannot connect to {where} ({err})") from None

    def run(
        self, jobs: Sequence[Job], after_run: Callable[[], object] | None = None
    ) -> dict[State, int]:
        from ray import tune

        self._connect()
        counts: dict[State, int] = {"done": 0, "resume": 0, "start": 0, "busy": 0}
        pending = []
        for job in jobs:
            if job.state == "done":
                counts["done"] += 1
            else:
                pending.append(job)
        if not pending:
            return counts
        by_label = {job.label: job for job in pending}

        def trial(config: dict[str, Any]) -> None:
            state = claim_and_run(by_label[config["label"]])
            tune.report({"state": state})

        def resources(config: dict[str, Any]) -> tune.PlacementGroupFactory:
            job = by_label[config["label"]]
            return tune.PlacementGroupFactory([{"CPU": job.cpus, "GPU": job.gpus}])

        trainable = tune.with_resources(trial, resources)
        quiet_tune()
        storage = self.storage or tempfile.mkdtemp(prefix="lgrl-ray-")
        tuner = tune.Tuner(
            trainable,
            param_space={"label": tune.grid_search(list(by_label))},
            tune_config=tune.TuneConfig(max_concurrent_trials=None),
            run_config=tune.RunConfig(
                storage_path=storage if "://" in storage else str(Path(storage).resolve()),
                name="lgrl-bench",
                failure_config=tune.FailureConfig(max_failures=self.max_failures),
                verbose=0,
                callbacks=[trial_lines(self.max_failures)],
            ),
        )
        results = tuner.fit()
        for index in range(len(results)):
            result = results[index]
            if result.error is not None:
                raise RuntimeError(
                    f"a Ray trial failed {self.max_failures + 1} times: {result.error}"
                ) from None
            label = (result.config or {})["label"]
            state: State = (result.metrics or {}).get("state", "start")
            counts[state] += 1
            say(f"{label} ({WHAT[state]} on Ray)")
        if after_run is not None:
            after_run()
        return counts


def quiet_tune() -> None:
    """Tune's own console output off: its boxes, its TensorBoard hint (each run writes its own
    TensorBoard logs) and a killed trial's traceback; :func:`trial_lines` says what happened."""
    os.environ["RAY_AIR_NEW_OUTPUT"] = "0"  # the legacy reporter, which verbose=0 silences
    os.environ["TUNE_DISABLE_AUTO_CALLBACK_LOGGERS"] = "1"
    logging.getLogger("ray.tune").setLevel(logging.CRITICAL)


def trial_lines(max_failures: int) -> Any:
    """A Tune callback that says, in one line each, where a trial started, that one died and is
    restarted from its run's checkpoint, and that one failed for good."""
    from ray.tune import Callback

    class TrialLines(Callback):
        def on_trial_start(
            self, iteration: int, trials: list[Any], trial: Any, **info: Any
        ) -> None:
            node = trial.node_ip
            say(f"{trial.config['label']}: started on Ray" + (f" ({node})" if node else ""))

        def on_trial_recover(
            self, iteration: int, trials: list[Any], trial: Any, **info: Any
        ) -> None:
            say(
                f"{trial.config['label']}: its process or node died; starting it again from its "
                f"checkpoint (restart {trial.num_failures} of {max_failures})"
            )

        def on_trial_error(
            self, iteration: int, trials: list[Any], trial: Any, **info: Any
        ) -> None:
            say(f"{trial.config['label']}: failed {max_failures + 1} times, given up")

    return TrialLines()


def _require_ray() -> None:
    try:
        import ray.tune  # noqa: F401  (the optional `ray` extra)
    except ImportError:
        raise InvalidOptionError(
            "--executor ray needs Ray Tune, which is not installed: `.venv/bin/pip install -e "
            "'.[ray]'` (or `pip install 'ray[tune]'`), or leave --executor out to train here"
        ) from None


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise InvalidOptionError(
            f"--address {address}: give the head node as HOST:PORT (e.g. 10.0.0.1:6379)"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as err:
        raise InvalidOptionError(
            f"--address {address}: no Ray head answers there ({err.strerror or err}); start one "
            "with `ray start --head` on that node, or leave --address out for a local cluster"
        ) from None


def _check_writable(path: Path) -> None:
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".lgrl-write-test-"):
            pass
    except OSError as err:
        raise InvalidOptionError(
            f"--storage {path}: cannot write there ({err.strerror or err}); give a folder this "
            "user can write that every node sees, or a URI such as s3://bucket/prefix"
        ) from None
