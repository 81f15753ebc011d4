"""ExploRLLM training: SAC on the object-centric tabletop, exploring with the LLM code policy.

Each RL step is one primitive. After ``warmup_steps`` of plain SAC, with probability ``epsilon``
the step's action comes from the code policy (high-level choice of primitive and object,
low-level heat-map sample of the residual) instead of the actor; the transition is stored either
way, so SAC learns off-policy from the code's good actions. ``epsilon=0`` is plain SAC.
Evaluation (fixed seeds, deterministic actor) reports success and the low-level error rate
(picks that attached nothing, per pick), the columns of the paper's Table I.

The run directory is every method's (:class:`lgrl.train.rundir.RunDir`): config.json,
provenance.json (the code of each start and resume), metrics.csv, TensorBoard events in tb/,
result.json, plots/success.png and checkpoints/last.pt (networks, optimisers, counters and the
exploration draws' generator; written atomically at every evaluation).
``resume`` continues from it with a fresh replay buffer, refilled for ``learning_starts``
steps before learning goes on (the buffer of image crops is GBs, too big to checkpoint often).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch.utils.tensorboard import SummaryWriter

from lgrl.envs.batched import quiet_maniskill_logs
from lgrl.errors import InvalidOptionError
from lgrl.explorllm.agent import HybridSACAgent, HybridSACConfig
from lgrl.explorllm.code_policy import (
    SHIPPED_HIGH_LEVEL,
    SHIPPED_LOW_LEVEL,
    CodePolicy,
    best_candidate,
    read_source,
)
from lgrl.explorllm.observe import ObservationBuilder, Perceived
from lgrl.explorllm.tasks import TABLETOP_TASKS
from lgrl.fileio import atomic_torch_save
from lgrl.report.plots import plot_success
from lgrl.rl.off_policy import earn_credit, spend_credit
from lgrl.rl.seeding import EVAL_SEED_BASE, SHOWCASE_SEED_BASE
from lgrl.train.progress import Progress
from lgrl.train.rundir import ResumePoint, RunDir
from lgrl.train.scalars import log_eval_row
from lgrl.train.stopping import RunStopped, StopRequest, stop_requests

#: An action source: perception -> (discrete (B,), residual (B, 2), code errors (B,) bool).
Actor = Callable[[Perceived], tuple[torch.Tensor, torch.Tensor, torch.Tensor]]


@dataclass
class ExplorllmConfig:
    """Everything one ExploRLLM run depends on (saved as config.json)."""

    task: str = "PlaceLetterInBowl-v1"
    layout: str = "NO"
    """initial layouts: NO (no overlap) or AO (overlap allowed)"""
    split: str = "train"
    """letters and colours trained on; evaluation also reports the held-out split"""
    steps: int = 25_000
    """RL steps (primitives) after the warm-up"""
    warmup_steps: int = 20_000
    """plain-SAC steps before code-policy exploration starts (the paper's 20k)"""
    epsilon: float = 0.2
    """probability of taking the code policy's action after the warm-up; 0 = plain SAC"""
    seed: int = 0
    eval_every: int = 2_500
    eval_episodes: int = 50
    crop_radius: float = 0.05
    """half-width of a crop (m); the detector's noise is half of it"""
    crop_pixels: int = 16
    updates_per_step: float = 1.0
    """gradient steps per RL step (fractions allowed: 0.5 = one update every other step)"""
    high_level: str = SHIPPED_HIGH_LEVEL
    """high-level code file (a path, or a shipped file's name)"""
    low_level: list[str] = field(default_factory=lambda: list(SHIPPED_LOW_LEVEL))
    """low-level code candidates; the best on ``candidate_episodes`` rollouts is kept"""
    candidate_episodes: int = 10
    sac: HybridSACConfig = field(default_factory=HybridSACConfig)

    def check(self) -> None:
        if self.task not in TABLETOP_TASKS:
            raise InvalidOptionError(
                f"ExploRLLM runs on {', '.join(TABLETOP_TASKS)}, not {self.task!r}"
            )
        if self.layout not in ("NO", "AO"):
            raise InvalidOptionError(f"--layout must be NO or AO, got {self.layout!r}")
        if not 0.0 <= self.epsilon <= 1.0:
            raise InvalidOptionError(f"--epsilon must be in [0, 1], got {self.epsilon}")
        for name in ("steps", "eval_every", "eval_episodes", "crop_pixels"):
            if getattr(self, name) < 1:
                raise InvalidOptionError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.warmup_steps < 0 or self.updates_per_step < 0:
            raise InvalidOptionError("warmup_steps and updates_per_step must be >= 0")

    @property
    def total_steps(self) -> int:
        return self.warmup_steps + self.steps


def make_tabletop(task: str, layout: str, split: str) -> Any:
    import lgrl.explorllm.tabletop  # noqa: F401  (registers the tasks)

    quiet_maniskill_logs()  # as every lgrl env shows ManiSkill's log (lgrl.envs.batched)
    return gym.make(task, num_envs=1, layout=layout, split=split, reward_mode="dense")


@dataclass
class EvalResult:
    success_rate: float
    low_level_error_rate: float
    picks: int
    episodes: int
    mean_steps: float

    def to_dict(self, prefix: str = "") -> dict[str, float]:
        return {f"{prefix}{k}": float(v) for k, v in asdict(self).items()}


#: ``lgrl eval --policy`` names of the code policy alone: 'code' acts closed loop (it sees a
#: failed pick and picks again) up to the task's step limit; 'cap' runs it open loop, as a
#: Code-as-Policies program does (see :func:`run_episodes`).
CODE_POLICIES = ("code", "cap")


def run_episodes(
    env: Any,
    builder: ObservationBuilder,
    actor: Actor,
    episodes: int,
    seed: int,
    open_loop: bool = False,
) -> EvalResult:
    """``episodes`` episodes from reset seeds ``seed, seed + 1, ...`` under ``actor``.

    ``open_loop`` scores the actor as a program that never looks back: one pick and one place per
    move of the command, and the episode is over at the first pick that attached nothing. On
    these tasks that is where an open-loop program's episode is lost (it would go on placing air,
    and the letter it missed never reaches its bowl), so the success is the program's."""
    successes, picks, failed, lengths = 0, 0, 0, []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        limit = 10_000
        for t in range(1, 10_000):
            perceived = builder.perceive(obs)
            if t == 1 and open_loop:
                limit = 2 * int((perceived.command >= 0).sum())
            discrete, residual, _ = actor(perceived)
            action = builder.to_env_action(perceived, discrete, residual)
            picks += int((action[:, 0] < 0.5).sum())
            obs, _, terminated, truncated, info = env.step(action)
            missed = int(info["last_pick_failed"].sum())
            failed += missed
            if bool(terminated.any() | truncated.any()) or t >= limit or (open_loop and missed):
                successes += int(info["success"].any())
                lengths.append(t)
                break
    return EvalResult(
        successes / episodes, failed / max(picks, 1), picks, episodes, float(np.mean(lengths))
    )


def code_actor(policy: CodePolicy) -> Actor:
    def act(perceived: Perceived) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        step = policy.act(perceived)
        return step.discrete, step.residual, step.errors

    return act


def agent_actor(agent: HybridSACAgent, deterministic: bool) -> Actor:
    def act(perceived: Perceived) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        discrete, residual = agent.act(perceived.flat, deterministic=deterministic)
        return discrete, residual, torch.zeros(len(discrete), dtype=torch.bool)

    return act


def choose_code_policy(
    cfg: ExplorllmConfig, env: Any, builder: ObservationBuilder
) -> tuple[CodePolicy, dict[str, Any]]:
    """Score each low-level candidate with the high-level code on rollouts; keep the best."""
    high = read_source(cfg.high_level)
    unwrapped = env.unwrapped

    def make(low: str) -> CodePolicy:
        return CodePolicy(
            high, low, unwrapped.num_letters, unwrapped.bowl_inner_radius, seed=cfg.seed
        )

    def score(low: str) -> float:
        with make(low) as policy:
            result = run_episodes(
                env,
                builder,
                code_actor(policy),
                cfg.candidate_episodes,
                SHOWCASE_SEED_BASE + cfg.seed,
            )
        # Success first; fewer low-level errors break ties.
        return result.success_rate - 1e-3 * result.low_level_error_rate

    sources = [read_source(name) for name in cfg.low_level]
    best, scores = best_candidate(sources, score)
    info = {"candidates": cfg.low_level, "scores": scores, "chosen": cfg.low_level[best]}
    return make(sources[best]), info


def plot_run(
    cfg: ExplorllmConfig, rows: list[dict[str, Any]], code_success: float, path: Path
) -> Path:
    """A run's evaluation success over training, beside the closed-loop code policy alone."""
    return plot_success(
        rows,
        code_success,
        path,
        f"{cfg.task} ({cfg.layout}), epsilon = {cfg.epsilon}",
        label="ExploRLLM" if cfg.epsilon > 0 else "SAC (epsilon = 0)",
        baseline_label="code policy alone, closed loop",
        # Plain SAC (epsilon 0) has no warm-up to end: nothing changes at warmup_steps.
        phase_start=(cfg.warmup_steps, "end of warm-up")
        if cfg.epsilon > 0 and 0 < cfg.warmup_steps < cfg.total_steps
        else None,
    )


@dataclass
class _Progress:
    """What the training loop carries from one step to the next."""

    perceived: Perceived
    credit: float = 0.0
    code_steps: int = 0
    code_errors: int = 0
    episode_return: float = 0.0
    #: Training episodes finished since the last evaluation: (return, success).
    finished: list[tuple[float, bool]] = field(default_factory=list)

    def since_last_eval(self) -> dict[str, float]:
        """The training episodes' figures for an evaluation row (then forgotten), and the code
        policy's counts so far. The paper's Table II reports the training return (exploration
        included)."""
        returns = [r for r, _ in self.finished]
        successes = [ok for _, ok in self.finished]
        row = {
            "train_return": float(np.mean(returns)) if returns else 0.0,
            "train_success": float(np.mean(successes)) if successes else 0.0,
            "train_episodes": len(self.finished),
            "code_steps": self.code_steps,
            "code_errors": self.code_errors,
        }
        self.finished = []
        return row


class ExplorllmTrainer:
    """One run; see the module docstring."""

    def __init__(
        self, cfg: ExplorllmConfig, out: str | Path, resume: bool = False, overwrite: bool = False
    ):
        cfg.check()
        self.cfg = cfg
        self.run = RunDir(out)
        # The run directory's rules are every method's: a run is never overwritten (unless
        # ``overwrite``: its files are removed, its code/ policy kept), and each start or
        # resume records its code version (provenance.json). Nothing is written before every
        # input (checkpoint, code policy) has been read and checked. The folder is claimed
        # while this trainer writes it (a second process is refused).
        # What is built is closed again if a later input is refused.
        with ExitStack() as built:
            self._claim = self.run.claim()
            built.callback(self._claim.release)
            self.run.check_start(resume, overwrite)
            self.env = make_tabletop(cfg.task, cfg.layout, cfg.split)
            built.callback(self.env.close)
            self.builder = ObservationBuilder(
                self.env.unwrapped, cfg.crop_radius, cfg.crop_pixels, seed=cfg.seed
            )
            # Evaluations (and the code policy's scoring) run on an env and detector of their own:
            # on the training env they would end the episode in flight, and the next stored
            # transition would join its stale observation to an evaluation episode's end.
            self.eval_env = make_tabletop(cfg.task, cfg.layout, cfg.split)
            built.callback(self.eval_env.close)
            self.eval_builder = ObservationBuilder(
                self.eval_env.unwrapped, cfg.crop_radius, cfg.crop_pixels, seed=cfg.seed
            )
            torch.manual_seed(cfg.seed)
            # A run never stores more than its steps: no need to hold (GBs of) crops it cannot fill.
            sac = replace(cfg.sac, buffer_size=min(cfg.sac.buffer_size, cfg.total_steps))
            self.agent = HybridSACAgent(self.builder.layout, sac, seed=cfg.seed)
            self.rng = np.random.default_rng(cfg.seed)
            self.step = 0
            self.rows: list[dict[str, Any]] = []
            #: The step this process resumed at (None for a fresh run), kept in result.json: a
            #: resumed run refilled its replay buffer there, which its curve should be read with.
            self.resumed_at: int | None = None
            if resume:
                state = self.run.load_checkpoint()
                self.agent.load_state_dict(state["agent"])
                self.step = int(state["step"])
                if "rng" in state:  # checkpoints written before it was kept lack it
                    self.rng.bit_generator.state = state["rng"]
                self.resumed_at = self.step
                self.rows = self.run.read_metrics()
            self.code, self.code_info = choose_code_policy(cfg, self.eval_env, self.eval_builder)
            built.callback(self.code.close)
            self.code_result = run_episodes(
                self.eval_env,
                self.eval_builder,
                code_actor(self.code),
                cfg.eval_episodes,
                EVAL_SEED_BASE + cfg.seed,
            )
            # The checkpoint holds no replay buffer (HybridSACAgent.state_dict's default).
            resumed = None if self.resumed_at is None else ResumePoint(self.step, False)
            self.run.start(asdict(cfg), resumed, overwrite)
            built.pop_all()  # built and started: close() owns them from here
        self.writer = SummaryWriter(str(self.run.tensorboard))

    def evaluate(self) -> EvalResult:
        actor = agent_actor(self.agent, deterministic=True)
        return run_episodes(
            self.eval_env,
            self.eval_builder,
            actor,
            self.cfg.eval_episodes,
            EVAL_SEED_BASE + self.cfg.seed,
        )

    def _checkpoint(self) -> None:
        atomic_torch_save(
            self.run.checkpoint,
            {
                "agent": self.agent.state_dict(),
                "step": self.step,
                "rng": self.rng.bit_generator.state,
            },
        )

    def train(self) -> dict[str, Any]:
        cfg = self.cfg
        obs, _ = self.env.reset(seed=cfg.seed)
        progress = _Progress(self.builder.perceive(obs))
        started, first_step = time.perf_counter(), self.step
        bar = Progress(cfg.total_steps, self.step, f"{cfg.task} ExploRLLM")  # lines in a log
        if self.step == 0:
            self._log_eval()
        with stop_requests() as stop:
            while self.step < cfg.total_steps:
                if stop.signum is not None:  # Ctrl-C or SIGTERM: keep the steps reached
                    bar.close()
                    self._checkpoint()
                    raise RunStopped(stop.signum, self.step, self.run.root)
                metrics = self._step(progress, stop)
                bar.update(1)
                if self.step % cfg.eval_every == 0 or self.step == cfg.total_steps:
                    rate = (self.step - first_step) / max(time.perf_counter() - started, 1e-9)
                    extra = {**progress.since_last_eval(), "steps_per_s": rate, **metrics}
                    result = self._log_eval(extra)
                    bar.report(eval=f"{result.success_rate:.2f}", sps=f"{rate:.1f}")
        bar.close()
        return self._finish()

    def _step(self, progress: _Progress, stop: StopRequest | None = None) -> dict[str, float]:
        """One primitive (the code policy's with probability epsilon after the warm-up), stored,
        then the updates it earns; returns the last update's losses (empty if none ran)."""
        cfg, perceived = self.cfg, progress.perceived
        explore = self.step >= cfg.warmup_steps and self.rng.random() < cfg.epsilon
        discrete, residual = self.agent.act(perceived.flat)
        if explore:
            step = self.code.act(perceived)
            ok = ~step.errors
            discrete = torch.where(ok, step.discrete, discrete)
            residual = torch.where(ok[:, None], step.residual, residual)
            progress.code_steps += 1
            progress.code_errors += int(step.errors.sum())
        action = self.builder.to_env_action(perceived, discrete, residual)
        obs, reward, terminated, truncated, info = self.env.step(action)
        next_perceived = self.builder.perceive(obs)
        self.agent.observe(
            perceived.flat, discrete, residual, reward.float().cpu(),
            next_perceived.flat, terminated.bool().cpu(),
        )  # fmt: skip
        progress.episode_return += float(reward.sum())
        if bool(terminated.any() | truncated.any()):
            progress.finished.append((progress.episode_return, bool(info["success"].any())))
            obs, _ = self.env.reset()
            next_perceived = self.builder.perceive(obs)
            progress.episode_return = 0.0
        progress.perceived = next_perceived
        self.step += 1
        metrics: dict[str, float] = {}
        # The update-to-data accounting of every off-policy learner (lgrl.rl.off_policy).
        credit = earn_credit(progress.credit, 1, cfg.updates_per_step, self.agent.ready_to_update())
        due, progress.credit = spend_credit(credit)
        for taken in range(due):
            if stop is not None and stop.signum is not None:  # answered between updates
                progress.credit += due - taken
                break
            metrics = self.agent.update()
        return metrics

    def _log_eval(self, extra: dict[str, float] | None = None) -> EvalResult:
        result = self.evaluate()
        self.rows.append({"step": self.step, **result.to_dict(), **(extra or {})})
        self.run.write_metrics(self.rows)
        log_eval_row(self.writer, self.rows[-1])
        self.writer.flush()
        self._checkpoint()
        plot_run(self.cfg, self.rows, self.code_result.success_rate, self.run.plots / "success.png")
        return result

    def _finish(self) -> dict[str, Any]:
        final = self.rows[-1]
        heldout_env = make_tabletop(self.cfg.task, self.cfg.layout, "heldout")
        builder = ObservationBuilder(
            heldout_env.unwrapped, self.cfg.crop_radius, self.cfg.crop_pixels, seed=self.cfg.seed
        )
        heldout = run_episodes(
            heldout_env,
            builder,
            agent_actor(self.agent, deterministic=True),
            self.cfg.eval_episodes,
            EVAL_SEED_BASE + self.cfg.seed,
        )
        heldout_env.close()
        result = {
            "task": self.cfg.task,
            "layout": self.cfg.layout,
            "epsilon": self.cfg.epsilon,
            "steps": self.step,
            "resumed_at": self.resumed_at,
            "success_rate": final["success_rate"],
            "low_level_error_rate": final["low_level_error_rate"],
            "train_return_last": final.get("train_return", float("nan")),
            "train_return_mean": float(
                np.mean([r["train_return"] for r in self.rows if "train_return" in r] or [np.nan])
            ),
            "heldout": heldout.to_dict(),
            "code_policy": self.code_result.to_dict(),
            "code_policy_provenance": list(self.code.provenance),
            "code_candidates": self.code_info,
        }
        self.run.write_json(self.run.result, result)
        return result

    def close(self) -> None:
        self.writer.close()
        self.code.close()
        self.env.close()
        self.eval_env.close()
        self._claim.release()


def config_from_dict(data: dict[str, Any]) -> ExplorllmConfig:
    fields = dict(data)
    sac = HybridSACConfig(**fields.pop("sac", {}))
    return ExplorllmConfig(**fields, sac=sac)


def config_from_run(out: str | Path, task: str) -> ExplorllmConfig:
    """The config of the run in ``out``, which must be a ``task`` ExploRLLM run."""
    run = RunDir(out)
    data = run.read_json(run.config)
    trained_on = data.get("task") if isinstance(data, dict) else None
    if trained_on is not None and trained_on != task:
        raise InvalidOptionError(f"{out} is a {trained_on} run, not {task}")
    try:
        cfg = config_from_dict(data)
    except TypeError as err:
        raise InvalidOptionError(f"{run.config} is not an ExploRLLM config ({err})") from None
    if cfg.task != task:
        raise InvalidOptionError(f"{out} is a {cfg.task} run, not {task}")
    return cfg


def evaluate_policy(
    task: str,
    policy: str,
    episodes: int,
    seed: int,
    layout: str | None = None,
    split: str | None = None,
) -> dict[str, Any]:
    """Evaluate ``policy`` (one of :data:`CODE_POLICIES`: the code policy alone, closed or open
    loop; else a run directory's actor) on ``episodes`` seeded episodes."""
    code_alone = policy in CODE_POLICIES
    cfg = ExplorllmConfig(task=task) if code_alone else config_from_run(policy, task)
    cfg.layout, cfg.split = layout or cfg.layout, split or cfg.split
    cfg.check()
    env = make_tabletop(task, cfg.layout, cfg.split)
    builder = ObservationBuilder(env.unwrapped, cfg.crop_radius, cfg.crop_pixels, seed=seed)
    extra: dict[str, Any] = {}
    try:
        if code_alone:
            code, extra["code_candidates"] = choose_code_policy(cfg, env, builder)
            with code:
                actor = code_actor(code)
                result = run_episodes(env, builder, actor, episodes, seed, policy == "cap")
            extra["provenance"] = list(code.provenance)
        else:
            agent = HybridSACAgent(builder.layout, cfg.sac, seed=seed)
            agent.load_state_dict(RunDir(policy).load_checkpoint()["agent"])
            result = run_episodes(env, builder, agent_actor(agent, True), episodes, seed)
    finally:
        env.close()
    return {"task": task, "policy": policy, "layout": cfg.layout, "split": cfg.split,
            **result.to_dict(), **extra}  # fmt: skip
