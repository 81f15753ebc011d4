"""Demonstrations from ManiSkill's motion-planning solutions, in the action space lgrl's agents use.

One attempt per episode seed, in three steps, each on the CPU simulator:

1. **Plan**: ManiSkill's solution for the task (``mani_skill.examples.motionplanning.panda``, mplib)
   solves the seeded episode in ``pd_joint_pos``; the joint targets it sends are recorded.
2. **Convert**: ManiSkill's own converter (``from_pd_joint_pos_to_ee``, what its
   ``replay_trajectory`` uses) re-runs the episode in ``pd_ee_delta_pose``, steering the TCP to the
   pose each joint target implies; the normalised ``[-1, 1]`` actions it sends are recorded.
3. **Replay**: those actions drive ``lgrl.envs.batched.make_env(task, 1)`` from the same seed, and
   that env's observations, rewards and flags are what is stored, up to the step the episode ends.
   An attempt is kept only if this replay succeeds, so every stored demo is one the agents' env
   reproduces: the conversion is judged by the env the demos are for, not by its own run.

The convert and replay envs allow :data:`REPLAY_MAX_EPISODE_STEPS` steps, because motion-planned
episodes run longer than the task's time limit (measured: PickCube 47-84 steps against ManiSkill's
50 and lgrl's 30, PegInsertionSide 113-185 against 100 and 75); a time limit is not part of the state observation, so the transitions are the ones an
agent sees, and the metadata records both limits next to the episode lengths.
"""

from __future__ import annotations

import contextlib
import datetime
import importlib.util
import io
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray

from lgrl.closing import Closing
from lgrl.demos.storage import ARRAY_NAMES, DemoSet
from lgrl.envs.adapters.base import TaskAdapter
from lgrl.envs.batched import BatchedEnv, EnvSpec, make_env, quiet_maniskill_logs
from lgrl.errors import LgrlError

PLAN_CONTROL_MODE = "pd_joint_pos"
CONTROL_MODE = "pd_ee_delta_pose"
OBS_MODE = "state"
#: Step limit of the convert and replay envs: above any motion-planned episode of the supported
#: tasks (PegInsertionSide's reach 185), so a demo ends by succeeding, never by a time limit.
REPLAY_MAX_EPISODE_STEPS = 1000

Outcome = Literal["kept", "plan_failed", "conversion_failed", "replay_failed", "too_long"]
Solver = Callable[..., Any]


class NoDemoSolutionError(LgrlError, ValueError):
    """A task that is unknown or has no motion-planning solution to make demos with."""


class DemoGenerationError(LgrlError, RuntimeError):
    """Demos cannot be made here (motion planner unusable) or not enough of them succeeded."""


def _require_motion_planner() -> None:
    """mplib 0.1.1 segfaults under numpy 2 instead of raising: refuse before importing it."""
    if int(np.__version__.split(".")[0]) >= 2:
        raise DemoGenerationError(
            f"ManiSkill's motion planner (mplib 0.1.1) crashes under numpy {np.__version__}; "
            "install numpy<2 (`pip install 'numpy<2'`)"
        )
    if importlib.util.find_spec("mplib") is None:
        raise DemoGenerationError(
            "ManiSkill's motion planner needs mplib; install it with `pip install mplib==0.1.1`"
        )


def motion_planning_solutions() -> dict[str, Solver]:
    """lgrl task id -> ManiSkill's ``solve(env, seed)``, for the Panda tasks ManiSkill solves."""
    _require_motion_planner()
    from mani_skill.examples.motionplanning.panda.run import MP_SOLUTIONS

    from lgrl.envs.registry import get_adapter, task_ids

    found: dict[str, Solver] = {}
    for task_id in task_ids():
        adapter = get_adapter(task_id)
        if adapter.robot.uid == "panda" and adapter.maniskill_id in MP_SOLUTIONS:
            found[task_id] = MP_SOLUTIONS[adapter.maniskill_id]
    return found


def solver_for(task: str) -> Solver:
    """The solution for ``task``; a one-line error naming the tasks that have one otherwise."""
    from lgrl.envs.registry import task_ids

    solutions = motion_planning_solutions()
    if task in solutions:
        return solutions[task]
    names = ", ".join(solutions)
    if task not in task_ids():
        raise NoDemoSolutionError(
            f"unknown task {task!r}; tasks with a motion-planning solution for demos: {names}"
        )
    raise NoDemoSolutionError(
        f"{task} has no ManiSkill motion-planning solution to make demos with; tasks that "
        f"have one: {names}"
    )


class _Recorder(gym.Wrapper[Any, Any, Any, Any]):
    """Records the action of every step, and makes a seeded reset re-draw the scene as
    :meth:`CpuBatchedEnv.reset` does, so all three envs start each seed from the same scene."""

    def __init__(self, env: gym.Env[Any, Any], redraw: bool):
        super().__init__(env)
        self.redraw = redraw
        self.actions: list[NDArray[Any]] = []

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        self.actions = []
        if seed is not None and self.redraw:
            options = {**(options or {}), "reconfigure": True}
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        # Full precision: the joint targets are re-sent as they were planned.
        self.actions.append(torch.as_tensor(action).detach().cpu().numpy().copy())
        return self.env.step(action)


def _flag(value: Any) -> bool:
    """ManiSkill's info flags are (1,)-tensors on a single env."""
    return bool(torch.as_tensor(value).reshape(-1)[0])


@dataclass
class Attempt:
    """What became of one seed."""

    seed: int
    outcome: Outcome
    seconds: float
    #: Transitions of the kept episode (None unless kept).
    length: int | None = None


@dataclass
class GenerationResult:
    """The kept demos (None if none) and every attempt, for the kept/attempted report."""

    demos: DemoSet | None
    attempts: list[Attempt] = field(default_factory=list)

    @property
    def attempted(self) -> int:
        return len(self.attempts)

    @property
    def kept(self) -> int:
        return sum(a.outcome == "kept" for a in self.attempts)

    @property
    def failures(self) -> dict[str, int]:
        return dict(Counter(a.outcome for a in self.attempts if a.outcome != "kept"))

    @property
    def seconds(self) -> float:
        return sum(a.seconds for a in self.attempts)


class DemoGenerator(Closing):
    """The three envs of one task, built once and reused for every seed (building them takes
    seconds, about as long as a few PickCube episodes)."""

    def __init__(self, task: str, max_episode_steps: int = REPLAY_MAX_EPISODE_STEPS):
        import mani_skill.envs  # noqa: F401  (registers ManiSkill's tasks)

        from lgrl.envs.registry import get_adapter

        self.solve = solver_for(task)
        self.task = task
        self.adapter: TaskAdapter = get_adapter(task)
        self.max_episode_steps = max_episode_steps
        quiet_maniskill_logs()
        redraw = self.adapter.cpu_reconfiguration_freq > 0
        self.plan_env = _Recorder(self._maniskill_env(PLAN_CONTROL_MODE), redraw)
        self.convert_env = _Recorder(self._maniskill_env(CONTROL_MODE), redraw)
        # Dense reward in the replay; the sparse one is the success flag (see _replay).
        self.replay_env: BatchedEnv = make_env(
            task,
            1,
            obs_mode=OBS_MODE,
            control_mode=CONTROL_MODE,
            reward_mode="normalized_dense",
            max_episode_steps=max_episode_steps,
            vectorization="sync",
        )

    def _maniskill_env(self, control_mode: str) -> gym.Env[Any, Any]:
        """A bare ManiSkill env with the make() arguments of the project's env but no
        observations (planning and conversion never read them)."""
        from lgrl.envs.registry import task_module_sources

        spec = EnvSpec(
            self.task,
            obs_mode="none",
            control_mode=control_mode,
            max_episode_steps=self.max_episode_steps,
            task_modules=task_module_sources(),
        )
        kwargs = spec.gym_kwargs(self.adapter, cpu=True)
        return self.adapter.make_env(num_envs=1, sim_backend="cpu", **kwargs)

    def close(self) -> None:
        self.plan_env.close()  # type: ignore[no-untyped-call]  # gymnasium leaves it unannotated
        self.convert_env.close()  # type: ignore[no-untyped-call]
        self.replay_env.close()

    def attempt(
        self, seed: int, fits: int | None = None
    ) -> tuple[Attempt, dict[str, NDArray[Any]] | None]:
        """Plan, convert and replay the episode of ``seed``; the arrays only if it is kept (and,
        with ``fits``, takes at most that many control steps)."""
        start = time.perf_counter()
        outcome: Outcome
        episode = None
        joint_actions = self._plan(seed)
        if joint_actions is None:
            outcome = "plan_failed"
        else:
            ee_actions = self._convert(seed, joint_actions)
            if ee_actions is None:
                outcome = "conversion_failed"
            else:
                episode = self._replay(seed, ee_actions)
                outcome = "kept" if episode is not None else "replay_failed"
        length = None if episode is None else len(episode["obs"])
        if length is not None and fits is not None and length > fits:
            outcome, episode = "too_long", None
        return Attempt(seed, outcome, time.perf_counter() - start, length), episode

    def _plan(self, seed: int) -> list[NDArray[Any]] | None:
        try:
            # The solutions print planner chatter; the progress bar is the report.
            with contextlib.redirect_stdout(io.StringIO()):
                result = self.solve(self.plan_env, seed=seed, debug=False, vis=False)
        except Exception:  # mplib raises anything; ManiSkill's run.py counts it a failed plan
            return None
        if isinstance(result, int) or not _flag(result[-1]["success"]):
            return None  # -1: no plan found; or a plan that did not solve the episode
        return list(self.plan_env.actions)

    def _convert(self, seed: int, joint_actions: list[NDArray[Any]]) -> NDArray[np.float32] | None:
        from mani_skill.trajectory.utils.actions.conversion import from_pd_joint_pos_to_ee

        self.plan_env.reset(seed=seed)
        self.convert_env.reset(seed=seed)
        info = from_pd_joint_pos_to_ee(
            output_mode=CONTROL_MODE,
            ori_actions=joint_actions,
            ori_env=self.plan_env,
            env=self.convert_env,
        )
        if "fail" in info:
            # ManiSkill's sparse reward is then success - fail, not the flag _replay stores.
            raise DemoGenerationError(
                f"{self.task} has a failure condition, which lgrl's demo rewards do not model yet"
            )
        if not _flag(info.get("success", False)):
            return None
        actions = np.stack([a.reshape(-1) for a in self.convert_env.actions])
        # The converter clips positions to the box and rotations to the unit ball already.
        assert np.abs(actions).max() <= 1.0 + 1e-5, "converted action outside [-1, 1]"
        clipped: NDArray[np.float32] = np.clip(actions, -1.0, 1.0).astype(np.float32)
        return clipped

    def _replay(self, seed: int, actions: NDArray[np.float32]) -> dict[str, NDArray[Any]] | None:
        """The transitions of ``actions`` in the project's env, up to where its episode ends
        (it auto-resets there, as in training); None unless it ends by succeeding."""
        env = self.replay_env
        obs, _ = env.reset(seed=seed)
        rows: dict[str, list[Any]] = {name: [] for name in ARRAY_NAMES}
        for action in actions:
            result = env.step(torch.from_numpy(action)[None])
            # ManiSkill's sparse reward is info["success"] for tasks without a failure
            # condition (checked in _convert): the flag the task state carries.
            success = float(result.final_state["success"].reshape(-1)[0])
            rows["obs"].append(obs[0].numpy())
            rows["action"].append(action)
            rows["reward_sparse"].append(success)
            rows["reward_dense"].append(float(result.reward[0]))
            rows["next_obs"].append(result.final_obs[0].numpy())
            rows["terminated"].append(bool(result.terminated[0]))
            rows["truncated"].append(bool(result.truncated[0]))
            obs = result.obs
            if bool(result.done[0]):
                break
        if not (rows["terminated"] and rows["terminated"][-1] and rows["reward_sparse"][-1] == 1):
            return None
        return {name: np.asarray(values) for name, values in rows.items()}


def generate_demos(
    task: str,
    n: int,
    seed: int = 0,
    max_attempts: int | None = None,
    on_attempt: Callable[[Attempt], None] | None = None,
    fits: int | None = None,
) -> GenerationResult:
    """Try seeds ``seed, seed + 1, ...`` until ``n`` demos are kept or ``max_attempts`` (default
    ``4 n + 10``: PegInsertionSide keeps about half) are used up. With ``fits``, a demo longer
    than that many control steps is not kept (outcome ``too_long``): a policy copying it could
    not succeed within the episode it is for. Never raises for too few kept: the caller decides
    (the CLI refuses to write a short file)."""
    from lgrl.provenance import collect, package_version

    limit = max_attempts if max_attempts is not None else 4 * n + 10
    result = GenerationResult(demos=None)
    episodes: list[dict[str, NDArray[Any]]] = []
    seeds: list[int] = []
    with DemoGenerator(task) as gen:
        for s in range(seed, seed + limit):
            if len(episodes) >= n:
                break
            attempt, episode = gen.attempt(s, fits)
            result.attempts.append(attempt)
            if episode is not None:
                episodes.append(episode)
                seeds.append(s)
            if on_attempt is not None:
                on_attempt(attempt)
        adapter, obs_dim = gen.adapter, gen.replay_env.obs_dim
        max_steps = gen.max_episode_steps
    if not episodes:
        return result
    arrays = {name: np.concatenate([e[name] for e in episodes]) for name in ARRAY_NAMES}
    provenance = collect()
    metadata: dict[str, Any] = {
        "task": task,
        "maniskill_id": adapter.maniskill_id,
        "control_mode": CONTROL_MODE,
        "obs_mode": OBS_MODE,
        "obs_dim": obs_dim,
        "action_dim": adapter.robot.action_dim,
        "action_bounds": [-1.0, 1.0],
        "rewards": {
            "reward_sparse": "ManiSkill's sparse reward: the success flag (1 on the last step)",
            "reward_dense": "ManiSkill's normalized_dense reward",
        },
        "seeds": seeds,
        "episode_lengths": [len(e["obs"]) for e in episodes],
        "requested": n,
        "attempted": result.attempted,
        "kept": len(episodes),
        "first_seed": seed,
        "failures": result.failures,
        "seconds": round(result.seconds, 2),
        "replay_max_episode_steps": max_steps,
        "kept_at_most_steps": fits,
        "maniskill_episode_steps": adapter.default_episode_steps,
        "lgrl_episode_steps": adapter.profile().episode_steps,
        "source": (
            "ManiSkill's motion-planning solution (mani_skill.examples.motionplanning.panda) in "
            f"{PLAN_CONTROL_MODE}, converted to {CONTROL_MODE} by ManiSkill's "
            "from_pd_joint_pos_to_ee, replayed in lgrl.envs.batched.make_env (CPU)"
        ),
        "versions": {
            "lgrl": provenance["lgrl"],
            "mani_skill": provenance["mani_skill"],
            "sapien": provenance["sapien"],
            "mplib": package_version("mplib"),
            "numpy": np.__version__,
            "torch": provenance["torch"],
        },
        "lgrl_git_commit": provenance["git_commit"],
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    result.demos = DemoSet(**arrays, metadata=metadata)
    return result
