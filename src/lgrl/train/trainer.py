"""The LGRL training loop (Algorithm 2 of the paper) with evaluation, checkpoints and reports.

One loop serves TD3, PPO and SAC, and LGRL as well as the baselines (:mod:`lgrl.train.methods`):
act -> step the env -> observe -> update when the agent is ready. For LGRL the env is the residual
env, inside which the affordance selector runs whenever a primitive starts; a baseline's policy acts
on the task env directly, with its method's reward. Every
``eval_every`` env steps the policy is evaluated deterministically; every ``checkpoint_every`` the
whole learner state is written atomically, so a killed run resumes from its last checkpoint with
``--resume`` (episodes in flight at the kill are restarted). A run stopped by Ctrl-C or SIGTERM
checkpoints at the step it reached before it stops (:mod:`lgrl.train.stopping`).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from lgrl.algorithms import get_algorithm
from lgrl.envs.batched import BatchedEnv, StepResult, make_env
from lgrl.envs.registry import TaskModuleError, get_adapter, load_task_module, task_ids
from lgrl.errors import InvalidOptionError, LgrlError
from lgrl.fileio import atomic_torch_save, atomic_write_text
from lgrl.planning.plan import Plan
from lgrl.planning.store import load_plan, plan_source, plan_to_json
from lgrl.report.plots import plot_selector, plot_success
from lgrl.report.video import write_mp4
from lgrl.residual.config import ResidualConfig
from lgrl.residual.env import ResidualEnv
from lgrl.rl import make_agent
from lgrl.rl.base import Agent
from lgrl.rl.off_policy import OffPolicyAgent
from lgrl.rl.seeding import (
    EVAL_SEED_BASE,
    SHOWCASE_SEED_BASE,
    capture_rng_state,
    restore_rng_state,
    seed_everything,
)
from lgrl.selector import AffordanceSelector
from lgrl.train.bounds import LEAST_COUNTS, MOST_RATIOS
from lgrl.train.config import TrainConfig, config_from_dict
from lgrl.train.evaluate import evaluate, make_eval_env
from lgrl.train.methods import RunContext, get_method
from lgrl.train.progress import Progress
from lgrl.train.rundir import ResumePoint, RunDir, RunDirError
from lgrl.train.scalars import log_eval_row, log_train_metrics
from lgrl.train.stopping import RunStopped, StopAsked, StopRequest, stop_requests
from lgrl.usercode import user_code_error


def validate(config: TrainConfig) -> None:
    """Refuse a config no run could train, for callers of the library: the CLI refuses the same
    counts earlier, where argparse reads them, naming the option (both read
    :data:`lgrl.train.bounds.LEAST_COUNTS`)."""
    get_adapter(config.task)
    get_algorithm(config.algo)
    get_method(config.method).check_inputs(config.demos, config.reward_file)
    for name, least in LEAST_COUNTS.items():
        value = getattr(config, name)
        if value is not None and value < least:  # None: the default (episode_steps)
            raise InvalidOptionError(f"{name.replace('_', '-')} must be >= {least}, got {value}")
    for name, most in MOST_RATIOS.items():
        ratio = getattr(config, name)
        if ratio is not None and not ratio <= most:  # NaN too
            raise InvalidOptionError(f"{name.replace('_', '-')} must be <= {most:g}, got {ratio}")


def read_run_config(run_dir: RunDir) -> TrainConfig:
    """A run's ``config.json`` as a config a run could train (its task modules loaded), or one
    :class:`RunDirError` naming the file: a hand-edited or damaged config is caught here, not
    as a traceback from deep inside an env or an agent."""
    data = run_dir.read_json(run_dir.config)
    try:
        config = config_from_dict(data)
    except Exception as err:  # dacite's: a missing field, a wrong type, an unknown key
        raise _not_a_run_config(run_dir, err) from None
    config.task_modules = _load_run_task_modules(run_dir, config)
    try:
        validate(config)
    except LgrlError as err:  # a count below its least, an unknown task, method or algorithm
        raise _not_a_run_config(run_dir, err) from None
    return config


def _load_run_task_modules(run_dir: RunDir, config: TrainConfig) -> list[str]:
    """Load the task modules a run recorded (a broken one is its own one-line error) and return
    those it still needs: a file that is gone is passed over when its task is registered
    already (``--task-module`` named its new place), else refused with that way out."""
    kept = []
    for source in config.task_modules:
        if source.endswith(".py") and not Path(source).exists():
            if config.task in task_ids():
                continue
            raise TaskModuleError(
                f"{run_dir.root} was trained with the task module {source}, which is gone: put "
                "it back there, or give its new place with --task-module FILE"
            )
        load_task_module(source)
        kept.append(source)
    return kept


def _not_a_run_config(run_dir: RunDir, err: Exception) -> RunDirError:
    first = f"{type(err).__name__}: {err}".splitlines()[0]
    return RunDirError(
        f"{run_dir.config} is not a valid run config ({first}); restore it or train anew"
    )


def check_run_files(config: TrainConfig) -> None:
    """Read and check a run's files without building its envs (``lgrl train --dry-run``): the
    plan, and the files its method trains from."""
    load_plan(plan_source(config.task, config.plan, config.plan_set), expected_task=config.task)
    episode_steps = config.episode_steps or get_adapter(config.task).profile().episode_steps
    context = RunContext(config.task, config.seed, episode_steps, config.demos, config.reward_file)
    get_method(config.method).check_files(context)


def build_agent(config: TrainConfig, obs_dim: int, act_dim: int, device: torch.device) -> Agent:
    """The configured learner, seeded by the run's seed."""
    seeded = dataclasses.replace(config.algo_config(), seed=config.seed)
    agent = make_agent(config.algo, obs_dim, act_dim, seeded, device)
    if isinstance(agent, OffPolicyAgent):  # a stop signal waits for this many at most
        agent.max_updates_per_call = UPDATES_PER_CALL
    return agent


#: Gradient steps per ``update`` call of an off-policy learner in training: a stop signal is
#: read between calls, so it waits for at most this many (a fraction of a second), however many
#: are due at one env step (``--utd``).
UPDATES_PER_CALL = 16


def learn_due_updates(agent: Agent, stop: StopRequest | None = None) -> dict[str, float]:
    """The updates due now, a call at a time until none is due or a stop signal came (the rest
    then stays due: the agent counts it, and its checkpoint keeps the count); the last call's
    metrics."""
    metrics = agent.update()
    while agent.ready_to_update() and (stop is None or stop.signum is None):
        metrics = agent.update()
    return metrics


def training_step(
    env: BatchedEnv,
    agent: Agent,
    obs: torch.Tensor,
    off_policy: bool,
    stop: StopRequest | None = None,
) -> tuple[StepResult, dict[str, float] | None]:
    """One env step of the loop: act, step, observe, and learn when the agent is ready.

    Off-policy agents learn while the simulator workers step (``step_async``/``step_wait``): the
    update sees the buffer up to the previous transition, a one-step lag that costs nothing in
    sample efficiency. On-policy agents update after observing, so the next action uses the new
    policy. Returns the step and the update's metrics (None when there was no update).
    """
    action = agent.act(obs)
    env.step_async(action)
    learn = off_policy and agent.ready_to_update()
    metrics = learn_due_updates(agent, stop) if learn else None
    out = env.step_wait()
    agent.observe(obs, action, out.reward, out.final_obs, out.terminated, out.truncated)
    if not off_policy and agent.ready_to_update():
        metrics = agent.update()
    return out, metrics


@dataclass
class TrainResult:
    run_dir: str
    success_rate: float
    llm_only_success: float
    steps: int
    episodes: int
    wall_s: float
    plot: str

    def to_dict(self) -> dict[str, Any]:
        return self.__dict__.copy()


@dataclass
class _Progress:
    """Counters and evaluation rows of a run: what a checkpoint stores besides the learner."""

    step: int = 0
    episodes: int = 0
    rows: list[dict[str, float]] = field(default_factory=list)
    llm_only: float | None = None
    #: The evaluation of ``step`` was cut short by a stop signal: the resume runs it first.
    eval_due: bool = False


class Trainer:
    def __init__(
        self, config: TrainConfig, run_dir: RunDir, resume: bool = False, overwrite: bool = False
    ):
        for source in config.task_modules:
            load_task_module(source)
        validate(config)
        self.config = config.resolved()
        self.run_dir = run_dir
        self.resume, self.overwrite = resume, overwrite
        self.adapter = get_adapter(config.task)
        self.episode_steps: int = self.config.episode_steps or self.adapter.profile().episode_steps
        self.residual: ResidualConfig = self.config.residual or self.adapter.profile().residual
        self.method = get_method(self.config.method)
        #: The stop request of the running loop, which evaluations read at every step.
        self._stop: StopRequest | None = None

    # ------------------------------------------------------------------ setup
    def run(self) -> TrainResult:
        """Check every input (run folder, plan, env, demonstrations, reward code) and build the
        run, then write its folder and train: a run refused for a bad input writes nothing (no
        half-made folder with a config but no run). The folder is claimed for the whole run: a
        second process writing it is refused (:meth:`RunDir.claim`)."""
        with self.run_dir.claimed():
            return self._run()

    def _run(self) -> TrainResult:
        cfg = self.config
        self.run_dir.check_start(self.resume, self.overwrite)
        if cfg.total_steps % cfg.num_envs:
            tqdm.write(
                f"note: env steps are counted {cfg.num_envs} at a time (one per env), so the run "
                f"trains {-(-cfg.total_steps // cfg.num_envs) * cfg.num_envs} env steps, not "
                f"{cfg.total_steps}: give a multiple of --num-envs for the exact count",
                file=sys.stderr,
            )
        torch.set_num_threads(cfg.torch_threads)
        seed_everything(cfg.seed)
        plan = load_plan(plan_source(cfg.task, cfg.plan, cfg.plan_set), expected_task=cfg.task)
        base = make_env(
            cfg.task,
            cfg.num_envs,
            cfg.backend,
            max_episode_steps=self.episode_steps,
            reward_mode=self.method.reward_mode,
            ignore_terminations=self.method.bootstrap_through_success,
        )
        env: BatchedEnv = base
        eval_env: BatchedEnv | None = None
        try:
            selector: AffordanceSelector | None = None
            context = RunContext(cfg.task, cfg.seed, self.episode_steps, cfg.demos, cfg.reward_file)
            if self.method.residual:
                selector = AffordanceSelector(
                    [len(p.alternatives) for p in plan.primitives], cfg.selector, seed=cfg.seed
                )
                env = ResidualEnv(base, plan, self.residual, selector=selector, selection="train")
            else:
                env = self.method.wrap_env(base, context)
            agent = build_agent(cfg, env.obs_dim, env.action_dim, env.device)
            if isinstance(env, ResidualEnv):
                env.value_fn = agent.value
                agent.segment_of = env.plan_step_of  # held exploration per plan step
                agent.acting_of = env.acting_of  # the gripper's residual acts in releases only
            self.method.prepare_agent(agent, base, context)
            eval_env = self._eval_env(plan, agent, selector)
            progress, resumed = (
                self._restore(agent, selector) if self.resume else (_Progress(), None)
            )
            self.run_dir.start(cfg.to_dict(), resumed, self.overwrite)
            if resumed is None:
                atomic_write_text(self.run_dir.plan, plan_to_json(plan))
            with stop_requests() as stop:
                self._stop = stop
                try:
                    return self._loop(env, eval_env, agent, selector, plan, progress, stop)
                except StopAsked as asked:  # an evaluation (or the video) cut short
                    self._checkpoint(agent, selector, progress, eval_due=True)
                    raise RunStopped(asked.signum, progress.step, self.run_dir.root) from None
                except Exception as err:
                    if user_code_error(err) is not None:  # resumable once the user fixed it
                        self._checkpoint(agent, selector, progress)
                    raise
        finally:
            env.close()  # the task env too, also when a wrapper or the agent failed to build
            if eval_env is not None:
                eval_env.close()

    def _eval_env(
        self,
        plan: Plan,
        agent: Agent,
        selector: AffordanceSelector | None,
        render: bool = False,
    ) -> BatchedEnv:
        """One CPU env evaluating ``agent``: LGRL's residual env with the selector's evaluation
        rule, or the bare task env for a baseline's policy."""
        cfg = self.config
        if self.method.residual:
            return make_eval_env(
                cfg.task,
                plan,
                self.episode_steps,
                self.residual,
                agent,
                render=render,
                seed=cfg.seed,
                selector=selector,
            )
        return make_env(
            cfg.task,
            1,
            max_episode_steps=self.episode_steps,
            reward_mode=self.method.reward_mode,
            render_mode="rgb_array" if render else None,
        )

    # ------------------------------------------------------------------ loop
    def _loop(
        self,
        env: BatchedEnv,
        eval_env: BatchedEnv,
        agent: Agent,
        selector: AffordanceSelector | None,
        plan: Plan,
        progress: _Progress,
        stop: StopRequest,
    ) -> TrainResult:
        cfg = self.config
        if progress.llm_only is None:
            progress.llm_only = self._llm_only_success(plan)
        writer = SummaryWriter(str(self.run_dir.tensorboard))
        start_wall, start_step = time.perf_counter(), progress.step
        recent: deque[float] = deque(maxlen=50)
        obs, _ = env.reset(seed=cfg.seed + progress.step)
        next_eval = (
            start_step
            if start_step == 0 or progress.eval_due
            else start_step + cfg.eval_every - start_step % cfg.eval_every
        )
        next_ckpt = start_step + cfg.checkpoint_every
        # A bar on a terminal, one line per evaluation in a log (lgrl.train.progress).
        bar = Progress(cfg.total_steps, start_step, f"{cfg.task} {self.method.run_label(cfg.algo)}")
        train_metrics: dict[str, float] = {}
        off_policy = get_algorithm(cfg.algo).off_policy
        try:  # closed on any error too, so its message starts on a line of its own
            while True:
                if progress.step >= next_eval or progress.step >= cfg.total_steps:
                    final = progress.step >= cfg.total_steps
                    sps = (progress.step - start_step) / max(time.perf_counter() - start_wall, 1e-9)
                    row = self._evaluate(eval_env, agent, selector, progress, recent, sps, final)
                    log_eval_row(writer, row)
                    bar.report(
                        eval=f"{row['success_rate']:.2f}",
                        llm_only=f"{progress.llm_only:.2f}",
                        sps=f"{sps:.0f}",
                    )
                    next_eval = progress.step + cfg.eval_every
                    if final:
                        break
                if stop.signum is not None:
                    self._checkpoint(agent, selector, progress)
                    raise RunStopped(stop.signum, progress.step, self.run_dir.root)
                if progress.step >= next_ckpt:
                    self._checkpoint(agent, selector, progress)
                    next_ckpt = progress.step + cfg.checkpoint_every
                out, metrics = training_step(env, agent, obs, off_policy, stop)
                train_metrics = metrics or train_metrics
                ever = out.episode_success  # the residual env records the selector's outcomes
                done = out.done.cpu()
                recent.extend(ever[done].float().tolist())
                progress.episodes += int(done.sum())
                obs = out.obs
                progress.step += env.num_envs
                bar.update(env.num_envs)
                if progress.step % 500 < env.num_envs:
                    log_train_metrics(writer, train_metrics, progress.step)
                    writer.add_scalar("train/success", _mean(recent), progress.step)
        finally:
            bar.close()
            writer.close()  # its events so far kept, also when a stop or an error ends the run
        self._checkpoint(agent, selector, progress)
        return self._finish(selector, agent, plan, progress, time.perf_counter() - start_wall)

    def _restore(
        self, agent: Agent, selector: AffordanceSelector | None
    ) -> tuple[_Progress, ResumePoint]:
        """Load the learner, the selector and the RNG state of the checkpoint: its counters, and
        where the run goes on from (for its provenance record)."""
        ckpt = self.run_dir.load_checkpoint()
        agent.load_state_dict(ckpt["agent"])
        if selector is not None:
            selector.load_state_dict(ckpt["selector"])
        restore_rng_state(ckpt["rng"])
        progress = _Progress(ckpt["step"], ckpt["episodes"], ckpt["rows"], ckpt["llm_only"])
        progress.eval_due = bool(ckpt.get("eval_due", False))  # absent from older checkpoints
        tqdm.write(
            f"resuming {self.run_dir.root} from its checkpoint at step {progress.step}",
            file=sys.stderr,
        )
        # Checkpoints from before the flag was written held experience exactly when they hold
        # the agent's "buffer" (off-policy) or "rollout" (PPO) entry.
        restored = bool(ckpt.get("experience", {"buffer", "rollout"} & ckpt["agent"].keys()))
        if not restored:
            tqdm.write(
                "warning: the checkpoint holds no replay buffer or part-collected rollout (the "
                "run was started without --save-buffer), so this run collects its experience "
                "afresh before it learns again and will differ from one left uninterrupted",
                file=sys.stderr,
            )
        return progress, ResumePoint(progress.step, restored)

    def _llm_only_success(self, plan: Plan) -> float:
        """The base policy's success, the plot's dashed line, on the very episodes every periodic
        evaluation runs (same reset seed, same draws over alternatives): a point below the line is
        the policy's doing, not the episodes'."""
        cfg = self.config
        with make_eval_env(
            cfg.task, plan, self.episode_steps, self.residual, None, seed=cfg.seed
        ) as base_env:
            result = evaluate(base_env, None, cfg.eval_episodes, self._eval_seed, stop=self._stop)
            return result.success_rate

    @property
    def _eval_seed(self) -> int:
        """Reset seed of every evaluation: one fixed episode set, so points compare."""
        return EVAL_SEED_BASE + self.config.seed

    def _evaluate(
        self,
        eval_env: BatchedEnv,
        agent: Agent,
        selector: AffordanceSelector | None,
        progress: _Progress,
        recent: deque[float],
        sps: float,
        final: bool,
    ) -> dict[str, float]:
        """One deterministic evaluation, appended to the rows and to metrics.csv."""
        cfg = self.config
        episodes = cfg.final_eval_episodes if final else cfg.eval_episodes
        result = evaluate(eval_env, agent, episodes, seed=self._eval_seed, stop=self._stop)
        row = {
            "step": progress.step,
            "success_rate": result.success_rate,
            "mean_return": result.to_dict()["mean_return"],
            "episodes": progress.episodes,
            "train_success": _mean(recent),
            "sps": sps,
            **(selector.stats_since_last_call() if selector is not None else {}),
        }
        progress.rows.append(row)
        self.run_dir.write_metrics(progress.rows)
        return row

    def _checkpoint(
        self,
        agent: Agent,
        selector: AffordanceSelector | None,
        progress: _Progress,
        eval_due: bool = False,
    ) -> None:
        atomic_torch_save(
            self.run_dir.checkpoint,
            {
                "step": progress.step,
                "episodes": progress.episodes,
                "agent": agent.state_dict(include_buffer=self.config.save_buffer),
                # Whether a resume gets back all the experience collected so far.
                "experience": self.config.save_buffer or not agent.holds_experience(),
                "selector": selector.state_dict() if selector is not None else None,
                "rng": capture_rng_state(),
                "rows": progress.rows,
                "llm_only": progress.llm_only,
                "eval_due": eval_due,
            },
        )

    def _finish(
        self,
        selector: AffordanceSelector | None,
        agent: Agent,
        plan: Plan,
        progress: _Progress,
        wall: float,
    ) -> TrainResult:
        cfg, rd = self.config, self.run_dir
        title = f"{self.method.run_label(cfg.algo)} on {cfg.task} (seed {cfg.seed})"
        rows, llm_only = progress.rows, float(progress.llm_only or 0.0)
        label = self.method.run_label(cfg.algo)
        plot = plot_success(rows, llm_only, rd.plots / "success.png", title, label)
        if selector is not None:
            names = [
                (s.signature(), [a.description for a in s.alternatives]) for s in plan.primitives
            ]
            plot_selector(rows, rd.plots / "affordances.png", title, names)
        if cfg.video_episodes > 0:
            with self._eval_env(plan, agent, selector, render=True) as video_env:
                frames = evaluate(
                    video_env,
                    agent,
                    cfg.video_episodes,
                    seed=SHOWCASE_SEED_BASE,
                    record_frames=True,
                    stop=self._stop,
                ).frames
            write_mp4(frames, rd.videos / "final.mp4", fps=int(round(1 / video_env.control_dt)))
        result = TrainResult(
            str(rd.root),
            rows[-1]["success_rate"],
            llm_only,
            progress.step,
            progress.episodes,
            wall,
            str(plot),
        )
        rd.write_json(rd.result, result.to_dict())
        return result


def _mean(values: deque[float]) -> float:
    return float(sum(values) / len(values)) if values else 0.0
