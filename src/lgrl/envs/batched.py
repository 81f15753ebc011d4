"""Batched environments: one interface over ManiSkill's CPU and GPU backends.

``make_env(task_id, num_envs)`` returns a :class:`BatchedEnv` whose ``reset``/``step`` take and return
torch tensors shaped ``(num_envs, ...)`` together with the privileged :class:`TaskState` the
primitives' goals and rewards need.

Auto-reset semantics (the same on both backends): when an env's episode ends in ``step`` (terminated
or truncated), it is reset within that same call. ``StepResult.obs``/``state`` then hold the first
observation/state of its new episode, while ``final_obs``/``final_state`` hold the ones that ended the
old episode. For envs that did not finish, ``final_obs`` equals ``obs``. Use ``final_obs`` as the
``next_obs`` of a transition and ``obs`` to act next.

CPU backend: ManiSkill allows one env per process on the CPU, so ``num_envs`` > 1 runs one env per
worker process (``gymnasium.vector.AsyncVectorEnv`` around ManiSkill's ``CPUGymWrapper``); each worker
packs its task state into ``info`` so no extra round trip is needed.
GPU backend: ManiSkill's native batching in one process with partial resets by ``env_idx``. It is
written against ManiSkill's documented GPU API and cannot be exercised on a machine without CUDA.
"""

from __future__ import annotations

import contextlib
import functools
import logging
from abc import ABC, abstractmethod
from collections.abc import Iterator
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from typing import Any, Literal, Self, SupportsFloat, cast

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray

from lgrl.envs.adapters import TaskAdapter
from lgrl.envs.episode_success import EpisodeSuccess
from lgrl.envs.registry import get_adapter, load_task_module, task_module_sources
from lgrl.envs.state import TaskState
from lgrl.errors import InvalidOptionError
from lgrl.stop_signals import leave_stop_signals_to_the_parent
from lgrl.usercode import in_one_line_across_processes

Backend = Literal["cpu", "gpu"]
STATE_INFO_KEY = "lgrl_state"


class _ManiSkillLogFilter(logging.Filter):
    """ManiSkill's logger, as lgrl shows it: each message once per process (ManiSkill repeats some
    at every env it builds or every reconfiguration), and never its notice that it falls back from
    CUDA rendering on a CPU machine (expected here, it would bury real warnings)."""

    def __init__(self) -> None:
        super().__init__()
        self._seen: set[str] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        if "sapien_cuda" in message or message in self._seen:
            return False
        self._seen.add(message)
        return True


def quiet_maniskill_logs() -> None:
    from mani_skill.utils.logging_utils import logger  # its name has a trailing space

    if not any(isinstance(f, _ManiSkillLogFilter) for f in logger.filters):
        logger.addFilter(_ManiSkillLogFilter())


@dataclass(frozen=True)
class EnvSpec:
    """Everything needed to build one task env, identically in every worker."""

    task_id: str
    obs_mode: str = "state"
    control_mode: str = "pd_ee_delta_pose"
    reward_mode: str = "sparse"
    max_episode_steps: int | None = None
    ignore_terminations: bool = False
    render_mode: str | None = None
    #: Task files a worker imports before building the env (user tasks; see the registry).
    task_modules: tuple[str, ...] = ()

    def gym_kwargs(self, adapter: TaskAdapter, cpu: bool) -> dict[str, Any]:
        kwargs: dict[str, Any] = dict(
            obs_mode=self.obs_mode,
            control_mode=self.control_mode,
            reward_mode=self.reward_mode,
            max_episode_steps=self.max_episode_steps or adapter.default_episode_steps,
            # Auto-resets pass no seed; without this ManiSkill draws their initial states from the
            # process's global torch RNG, which anything else in the process also consumes, so
            # every episode after an env's first would differ between two runs of one seed.
            enhanced_determinism=True,
            **adapter.make_kwargs,
        )
        if cpu and adapter.cpu_reconfiguration_freq:
            kwargs["reconfiguration_freq"] = adapter.cpu_reconfiguration_freq
        if self.render_mode:
            kwargs["render_mode"] = self.render_mode
        return kwargs


@dataclass
class StepResult:
    """Outputs of one batched step; see the module docstring for the auto-reset semantics."""

    obs: torch.Tensor
    reward: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    state: TaskState
    final_obs: torch.Tensor
    final_state: TaskState
    #: (N,) bool on the CPU: the episode succeeded at some step so far (for an env that ended, the
    #: ended episode's), kept by the backend (:class:`~lgrl.envs.episode_success.EpisodeSuccess`).
    episode_success: torch.Tensor
    #: Extra per-env tensors (N, ...) a wrapper reports, e.g. the residual env's primitive index.
    info: dict[str, torch.Tensor] = field(default_factory=dict)

    @property
    def done(self) -> torch.Tensor:
        return self.terminated | self.truncated


class BatchedEnv(ABC):
    """A batch of ``num_envs`` copies of one task, stepped together."""

    def __init__(self, spec: EnvSpec, num_envs: int, device: torch.device):
        self.spec = spec
        self.adapter = get_adapter(spec.task_id)
        self.num_envs = num_envs
        self.device = device
        self.max_episode_steps = spec.max_episode_steps or self.adapter.default_episode_steps
        self.action_dim = self.adapter.robot.action_dim
        #: Seconds of simulated time per control step (ManiSkill's 1 / control_freq).
        self.control_dt: float = 0.05
        self.obs_dim: int = 0
        self._episode_success = EpisodeSuccess(num_envs)

    @abstractmethod
    def reset(self, seed: int | None = None) -> tuple[torch.Tensor, TaskState]:
        """Reset every env; env i is seeded with ``seed + i`` when a seed is given. On CPU every
        episode from a seeded reset on, auto-resets included, then depends on the seed alone
        (a seeded reset rebuilds the scene: ~0.16 s, so seed once per evaluation, not per
        episode)."""

    @abstractmethod
    def step(self, action: torch.Tensor) -> StepResult:
        """Apply (num_envs, action_dim) actions in [-1, 1]; auto-resets finished envs."""

    def step_async(self, action: torch.Tensor) -> None:
        """Start a step and return at once, so the caller can learn while the simulators run.

        ``step_wait`` finishes it. Backends that cannot overlap simply step in ``step_wait``.
        """
        self._pending_action = action

    def step_wait(self) -> StepResult:
        return self.step(self._pending_action)

    @abstractmethod
    def render(self) -> NDArray[np.uint8]:
        """RGB frames (num_envs, H, W, 3) uint8; needs ``render_mode='rgb_array'``."""

    @abstractmethod
    def close(self) -> None: ...

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _StateInInfo(gym.Wrapper[Any, Any, Any, Any]):
    """Worker-side wrapper: adds the packed task state to every ``info`` (reset and step)."""

    def __init__(self, env: gym.Env[Any, Any], adapter: TaskAdapter, in_worker: bool = False):
        super().__init__(env)
        self.adapter = adapter
        self.in_worker = in_worker
        self.layout = adapter.layout()
        base: Any = env.unwrapped  # ManiSkill's BaseEnv (untyped)
        self.control_dt = 1.0 / float(base.control_freq)

    def _with_state(self, info: dict[str, Any]) -> dict[str, Any]:
        state = self.adapter.read_state(self.env.unwrapped, info)
        info[STATE_INFO_KEY] = self.layout.pack(state)[0].numpy()
        return info

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        with _user_errors_in_one_line(self.in_worker):
            obs, info = self.env.reset(**kwargs)
            return obs, self._with_state(info)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        with _user_errors_in_one_line(self.in_worker):
            obs, reward, terminated, truncated, info = self.env.step(action)
            return obs, reward, terminated, truncated, self._with_state(info)


def _user_errors_in_one_line(in_worker: bool) -> AbstractContextManager[None]:
    """In a worker process, a user's task code failing leaves as its one line
    (:func:`lgrl.usercode.in_one_line_across_processes`); in the learner's own process the
    CLI finds its frame in the traceback itself."""
    return in_one_line_across_processes() if in_worker else contextlib.nullcontext()


@contextlib.contextmanager
def _worker_errors_raised_once() -> Iterator[None]:
    """gymnasium prints a worker's error as three lines before raising it again here; the
    error raised says it all, so those lines are left out while the workers are called."""
    import gymnasium.logger

    level = gymnasium.logger.min_level
    gymnasium.logger.min_level = gymnasium.logger.DISABLED
    try:
        yield
    finally:
        gymnasium.logger.min_level = level


class EnvWrapper(BatchedEnv):
    """A batched env over another one: same task, batch and timing; subclasses change a part."""

    def __init__(self, env: BatchedEnv):
        self.inner = env
        self.spec = env.spec
        self.adapter = env.adapter
        self.num_envs = env.num_envs
        self.device = env.device
        self.max_episode_steps = env.max_episode_steps
        self.control_dt = env.control_dt
        self.action_dim = env.action_dim
        self.obs_dim = env.obs_dim

    def reset(self, seed: int | None = None) -> tuple[torch.Tensor, TaskState]:
        return self.inner.reset(seed=seed)

    def step(self, action: torch.Tensor) -> StepResult:
        self.step_async(action)
        return self.step_wait()

    def step_async(self, action: torch.Tensor) -> None:
        self.inner.step_async(action)

    def step_wait(self) -> StepResult:
        return self.inner.step_wait()

    def render(self) -> NDArray[np.uint8]:
        return self.inner.render()

    def close(self) -> None:
        self.inner.close()


def _make_cpu_worker(spec: EnvSpec, own_process: bool) -> gym.Env[Any, Any]:
    import mani_skill.envs  # noqa: F401  (registers the ManiSkill tasks in this process)
    from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

    if own_process:
        # One simulator per process on a few cores: intra-op threads would only fight each
        # other. An env in the learner's process leaves the learner's threads as they are.
        torch.set_num_threads(1)
        leave_stop_signals_to_the_parent()
    quiet_maniskill_logs()
    with _user_errors_in_one_line(own_process):
        for source in spec.task_modules:
            load_task_module(source)
        adapter = get_adapter(spec.task_id)
        kwargs = spec.gym_kwargs(adapter, cpu=True)
        env = adapter.make_env(num_envs=1, sim_backend="cpu", **kwargs)
    env = CPUGymWrapper(env, ignore_terminations=spec.ignore_terminations)
    return _StateInInfo(env, adapter, in_worker=own_process)


class CpuBatchedEnv(BatchedEnv):
    """``num_envs`` CPU simulators: in-process for one env, one worker process each otherwise."""

    def __init__(self, spec: EnvSpec, num_envs: int, vectorization: str = "auto"):
        super().__init__(spec, num_envs, torch.device("cpu"))
        use_async = vectorization == "async" or (vectorization == "auto" and num_envs > 1)
        fns = [functools.partial(_make_cpu_worker, spec, use_async) for _ in range(num_envs)]
        with _worker_errors_raised_once():
            self._vec = (
                gym.vector.AsyncVectorEnv(fns, context="forkserver")
                if use_async
                else gym.vector.SyncVectorEnv(fns)
            )
        self._workers_broken = False
        self._layout = self.adapter.layout()
        obs_shape = self._vec.single_observation_space.shape
        assert obs_shape is not None, "ManiSkill's state observation space has a shape"
        self.obs_dim = int(np.prod(obs_shape))
        self.control_dt = float(self._vec.get_attr("control_dt")[0])

    @contextlib.contextmanager
    def _calling_workers(self) -> Iterator[None]:
        """A call into the workers. An error raised by one leaves them broken (gymnasium has
        closed its pipe, and would wait on it in ``close``), so ``close`` then ends them."""
        try:
            with _worker_errors_raised_once():
                yield
        except BaseException:
            self._workers_broken = True
            raise

    def _states(self, infos: Any) -> TaskState:
        return self._layout.unpack(torch.as_tensor(np.stack(list(infos)), dtype=torch.float32))

    def reset(self, seed: int | None = None) -> tuple[torch.Tensor, TaskState]:
        seeds = None if seed is None else [seed + i for i in range(self.num_envs)]
        # A seeded reset rebuilds the scene, so what follows depends on the seed alone: a plain
        # reset keeps PhysX's contact state from earlier episodes, and the same actions from the
        # same initial poses then drift apart at the first contact.
        options = {"reconfigure": True} if seed is not None else None
        with self._calling_workers():
            obs, info = self._vec.reset(seed=seeds, options=options)
        state = self._states(info[STATE_INFO_KEY])
        self._episode_success.reset(state)
        return torch.as_tensor(obs, dtype=torch.float32), state

    def step(self, action: torch.Tensor) -> StepResult:
        self.step_async(action)
        return self.step_wait()

    def step_async(self, action: torch.Tensor) -> None:
        self._vec.step_async(action.detach().cpu().numpy())

    def step_wait(self) -> StepResult:
        with self._calling_workers():
            obs, reward, terminated, truncated, info = self._vec.step_wait()
        obs_t = torch.as_tensor(obs, dtype=torch.float32)
        state = self._states(info[STATE_INFO_KEY])
        final_obs, final_state = obs_t, state
        done = np.logical_or(terminated, truncated)
        done_t = torch.as_tensor(done, dtype=torch.bool)
        if done.any():
            final_obs = obs_t.clone()
            final_flat = self._layout.pack(state).clone()
            for i in np.flatnonzero(done):
                final_obs[i] = torch.as_tensor(info["final_observation"][i], dtype=torch.float32)
                final_flat[i] = torch.as_tensor(info["final_info"][i][STATE_INFO_KEY])
            final_state = self._layout.unpack(final_flat)
        episode_success = self._episode_success.step(final_state, state, done_t)
        return StepResult(
            obs=obs_t,
            reward=torch.as_tensor(reward, dtype=torch.float32),
            terminated=torch.as_tensor(terminated, dtype=torch.bool),
            truncated=torch.as_tensor(truncated, dtype=torch.bool),
            state=state,
            final_obs=final_obs,
            final_state=final_state,
            episode_success=episode_success,
        )

    def render(self) -> NDArray[np.uint8]:
        return np.stack(self._vec.call("render"))

    def close(self) -> None:
        # Workers an error broke are ended, not waited on; gymnasium would warn of the step
        # they left pending, which the error itself has reported already.
        with _worker_errors_raised_once() if self._workers_broken else contextlib.nullcontext():
            # gymnasium leaves close() unannotated
            self._vec.close(terminate=self._workers_broken)  # type: ignore[no-untyped-call]


class GpuBatchedEnv(BatchedEnv):
    """All envs in one ManiSkill GPU simulation (``sim_backend='gpu'``), partial resets by index."""

    def __init__(self, spec: EnvSpec, num_envs: int):
        import mani_skill.envs  # noqa: F401

        super().__init__(spec, num_envs, torch.device("cuda"))
        self._env = self.adapter.make_env(
            num_envs=num_envs,
            sim_backend="gpu",
            **spec.gym_kwargs(self.adapter, cpu=False),
        )
        base: Any = self._env.unwrapped  # ManiSkill's BaseEnv (untyped)
        self._base = base
        self.obs_dim = int(np.prod(base.single_observation_space.shape))
        self.control_dt = 1.0 / float(base.control_freq)

    def reset(self, seed: int | None = None) -> tuple[torch.Tensor, TaskState]:
        obs, info = self._env.reset(seed=seed)
        state = self.adapter.read_state(self._base, info)
        self._episode_success.reset(state)
        return obs.float(), state

    def step(self, action: torch.Tensor) -> StepResult:
        # ManiSkill's GPU env returns batched tensors where gymnasium's types say scalars.
        obs, reward, term, trunc, info = cast(
            tuple[Any, Any, Any, Any, dict[str, Any]], self._env.step(action.to(self.device))
        )
        terminated = torch.as_tensor(term, device=self.device).bool().reshape(-1)
        if self.spec.ignore_terminations:
            terminated = torch.zeros_like(terminated)
        truncated = torch.as_tensor(trunc, device=self.device).bool().reshape(-1)
        truncated = truncated.expand_as(terminated)
        obs = obs.float()
        state = self.adapter.read_state(self._base, info)
        final_obs, final_state = obs, state
        done = terminated | truncated
        if done.any():
            final_obs, final_state = obs.clone(), state
            obs, _ = self._env.reset(options={"env_idx": done.nonzero().reshape(-1)})
            obs = obs.float()
            state = self.adapter.read_state(self._base)
        episode_success = self._episode_success.step(final_state, state, done)
        return StepResult(
            obs,
            reward.float(),
            terminated,
            truncated,
            state,
            final_obs,
            final_state,
            episode_success,
        )

    def render(self) -> NDArray[np.uint8]:
        # ManiSkill renders the whole batch as one (N, H, W, 3) uint8 tensor.
        frames: NDArray[np.uint8] = cast(torch.Tensor, self._env.render()).cpu().numpy()
        return frames

    def close(self) -> None:
        self._env.close()  # type: ignore[no-untyped-call]  # gymnasium leaves close() unannotated


def make_env(
    task_id: str,
    num_envs: int,
    backend: Backend = "cpu",
    *,
    obs_mode: str = "state",
    control_mode: str = "pd_ee_delta_pose",
    reward_mode: str = "sparse",
    max_episode_steps: int | None = None,
    ignore_terminations: bool = False,
    render_mode: str | None = None,
    vectorization: str = "auto",
) -> BatchedEnv:
    """Build a batched env of ``num_envs`` copies of ``task_id``.

    ``max_episode_steps`` defaults to ManiSkill's length for the task. ``vectorization`` (CPU only):
    ``auto`` = in-process for 1 env and a worker process per env otherwise, or force ``sync`` /
    ``async``. Raises a one-line :class:`~lgrl.errors.LgrlError` for unknown tasks or bad options.
    """
    get_adapter(task_id)  # validate before spawning anything
    quiet_maniskill_logs()
    if num_envs < 1:
        raise InvalidOptionError(f"num_envs must be >= 1, got {num_envs}")
    if vectorization not in ("auto", "sync", "async"):
        raise InvalidOptionError(
            f"vectorization must be auto, sync or async, got {vectorization!r}"
        )
    spec = EnvSpec(
        task_id,
        obs_mode,
        control_mode,
        reward_mode,
        max_episode_steps,
        ignore_terminations,
        render_mode,
        task_module_sources(),
    )
    if backend == "cpu":
        return CpuBatchedEnv(spec, num_envs, vectorization)
    if backend == "gpu":
        if not torch.cuda.is_available():
            raise InvalidOptionError(
                "backend 'gpu' needs a CUDA build of torch and an NVIDIA GPU; use backend 'cpu' here"
            )
        return GpuBatchedEnv(spec, num_envs)
    raise InvalidOptionError(f"backend must be 'cpu' or 'gpu', got {backend!r}")
