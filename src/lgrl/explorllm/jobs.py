"""ExploRLLM runs as benchmark jobs (:class:`lgrl.bench.executors.Job`), so its tables train on
the executors ``lgrl bench`` uses: one after another in this process, or as Ray Tune trials.

The work is a function of this library, not of a script, so that a Ray worker can import it.
"""

from __future__ import annotations

import shutil
import time
from functools import partial
from pathlib import Path

from lgrl.bench.executors import Job
from lgrl.explorllm.train import ExplorllmConfig, ExplorllmTrainer
from lgrl.provenance import process_commit
from lgrl.train.rundir import RunDir


def train_row(cfg: ExplorllmConfig, out: Path, resume_unfinished: bool, resume: bool) -> None:
    """Train ``cfg`` into ``out``; its result also gets the wall time and the commit this process
    started with. An unfinished run (``resume``: it has a checkpoint) resumes only when
    ``resume_unfinished``: a resumed run refills a fresh replay buffer (the buffer of image crops
    is not checkpointed), which changes its curve, so by default it starts over, and what it had
    is kept beside it in ``OUT.unfinished``, not deleted."""
    if resume and not resume_unfinished:
        aside = out.with_name(out.name + ".unfinished")
        shutil.rmtree(aside, ignore_errors=True)
        out.rename(aside)
        print(f"{out}: unfinished, starts over (the old run is in {aside})", flush=True)
        resume = False
    started = time.perf_counter()
    trainer = ExplorllmTrainer(cfg, out, resume=resume, overwrite=True)  # the job's own folder
    try:
        result = trainer.train()
    finally:
        trainer.close()
    result["wall_s"] = time.perf_counter() - started
    result["commit"] = process_commit()
    run = RunDir(out)
    run.write_json(run.result, result)


def row_job(cfg: ExplorllmConfig, out: Path, resume_unfinished: bool = False) -> Job:
    """The job that trains one table row into ``out`` (one CPU: ExploRLLM runs one env)."""
    return Job(out.name, out, partial(train_row, cfg, out, resume_unfinished), cpus=1.0)
