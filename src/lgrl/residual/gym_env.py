"""LGRL's residual MDP as a plain ``gymnasium.Env``, so other RL libraries can learn the residual.

:class:`ResidualGymEnv` owns one CPU task env (``make_env(task, 1)``), a :class:`ResidualEnv` over
it in selection mode ``"train"`` and its own :class:`AffordanceSelector`: the plan's base policy
drives the robot, the library's agent outputs the residual a_re ∈ [-1, 1]^7, and whenever a
primitive starts the selector picks one of the plan's alternatives. The selector scores
alternatives with ``value_fn`` (a critic, (N, obs_dim) -> (N,)); :func:`attach_sb3_critic` makes
one from a Stable-Baselines3 TD3 / DDPG / SAC model, Q1(s, actor(s)) as LGRL's own TD3 does
(eq. 7). Without one, all alternatives score 0 and the choice follows the uncertainty scores alone
(what the selector does during its warm-up anyway). :class:`ResidualVectorEnv` is the same over
``num_envs`` simulators with one shared selector, as a gymnasium ``VectorEnv``.

Why a separate module rather than ``lgrl/gym.py``: it is a view of the residual MDP and lives next
to it; a top-level module named ``gym`` would read like the legacy ``gym`` package in imports and
tracebacks.

Auto-reset: the batched env resets a finished env inside ``step``. Gymnasium wants the episode's
last observation from ``step`` and the next episode's first one from ``reset``; so ``step`` returns
the final observation and keeps the already-reset one, which the following unseeded ``reset()``
returns without touching the simulator. A seeded ``reset(seed=...)`` always resets the simulator
(the auto-reset episode was not drawn from that seed). Calling ``step`` after an episode ended
without ``reset`` raises :class:`gymnasium.error.ResetNeeded`: the simulator is already in the
next episode, whose first observation the caller has not seen.

Episode statistics: ``info["is_success"]`` (success at any step of the episode so far, ManiSkill's
``success_once``) is what SB3 logs as ``rollout/success_rate`` and what
``Monitor(env, info_keywords=("is_success",))`` writes per episode; return and length come from
SB3's ``Monitor`` (which SB3 adds by itself) or ``gymnasium.wrappers.RecordEpisodeStatistics``.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any, SupportsFloat, cast

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray

from lgrl.envs.batched import StepResult, make_env
from lgrl.envs.registry import get_adapter
from lgrl.errors import InvalidOptionError
from lgrl.planning.plan import Plan
from lgrl.planning.store import load_plan
from lgrl.residual.config import ResidualConfig
from lgrl.residual.env import ResidualEnv, Selection, ValueFn
from lgrl.rl.seeding import derive_seed, generator_state, make_generator
from lgrl.selector import AffordanceSelector, SelectorConfig

if TYPE_CHECKING:
    from stable_baselines3 import SAC, TD3

Obs = NDArray[np.float32]
Action = NDArray[np.float32]


def build_residual_env(
    task: str,
    num_envs: int,
    plan: Plan | str | os.PathLike[str] | None = None,
    residual: ResidualConfig | None = None,
    seed: int = 0,
    episode_steps: int | None = None,
    value_fn: ValueFn | None = None,
    selector_config: SelectorConfig | None = None,
    render_mode: str | None = None,
) -> ResidualEnv:
    """The residual env the gymnasium views own: ``make_env(task, num_envs)`` (CPU), the plan
    (a :class:`Plan`, a plan file, or None for the task's shipped plan), the task profile's
    residual tunables and episode length unless given (as ``lgrl train`` uses), and a fresh
    :class:`AffordanceSelector` in selection mode ``train``. Bad arguments fail before any
    simulator starts."""
    adapter = get_adapter(task)  # unknown task ids fail here
    if render_mode not in (None, "rgb_array"):
        raise InvalidOptionError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
    if not isinstance(plan, Plan):
        plan = load_plan(task if plan is None else plan, expected_task=task)
    profile = adapter.profile()
    selector = AffordanceSelector(
        [len(p.alternatives) for p in plan.primitives], selector_config, seed=seed
    )
    base = make_env(
        task,
        num_envs,
        max_episode_steps=episode_steps or profile.episode_steps,
        render_mode=render_mode,
    )
    try:
        return ResidualEnv(
            base,
            plan,
            residual or profile.residual,
            selector=selector,
            value_fn=value_fn,
            selection="train",
            seed=seed,
        )
    except BaseException:
        base.close()
        raise


class _SelectorControls:
    """What both gymnasium views let the user set on the selector: the critic and the mode."""

    residual: ResidualEnv

    @property
    def selector(self) -> AffordanceSelector:
        """The selector choosing among the plan's alternatives (its uncertainty scores, warm-up
        count and training outcomes; ``state_dict`` checkpoints it)."""
        return self.residual.selector

    @property
    def value_fn(self) -> ValueFn | None:
        """The critic scoring alternatives, (N, obs_dim) float32 torch -> (N,)."""
        return self.residual.value_fn

    @value_fn.setter
    def value_fn(self, fn: ValueFn | None) -> None:
        self.residual.value_fn = fn

    @property
    def selection(self) -> Selection:
        """``train`` (default: sample, decay uncertainty, record outcomes), ``evaluate`` (the
        selector's evaluation rule, nothing recorded) or ``uniform`` (the LLM-only policy)."""
        return self.residual.selection

    @selection.setter
    def selection(self, mode: Selection) -> None:
        if mode not in ("train", "evaluate", "uniform"):
            raise InvalidOptionError(f"selection must be train, evaluate or uniform, got {mode!r}")
        self.residual.selection = mode

    def _reseed_selector(self, seed: int) -> None:
        """Restart the selector's sampling stream from ``seed`` (through its checkpoint API, which
        keeps its uncertainty scores, warm-up count and outcomes)."""
        selector = self.residual.selector
        state = selector.state_dict()
        state["generator"] = generator_state(make_generator(derive_seed(seed, "selector")))
        selector.load_state_dict(state)


class ResidualGymEnv(_SelectorControls, gym.Env[Obs, Action]):
    """One LGRL residual env (task + plan + selector) behind the gymnasium API; numpy in and out.

    ``plan``: a :class:`Plan`, a plan file, or None for the task's shipped plan. ``residual``: the
    residual MDP's tunables (default: the task's profile). ``episode_steps``: default the task
    profile's (the LGRL reference's) length, as ``lgrl train`` uses. ``seed`` seeds the selector and
    the first ``reset()`` that passes no seed. ``value_fn`` scores alternatives (settable later,
    e.g. by :func:`attach_sb3_critic`, once the library's model exists).

    Info of every step: ``success`` (the task's success at this step), ``is_success`` (at any step
    of this episode), ``primitive`` (the primitive that acted; P = plan finished) and ``chosen``
    (P,) int64, the alternative each primitive took in this episode (0 for primitives not reached).
    ``reset`` reports ``chosen`` as far as the new episode has chosen.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        task: str,
        plan: Plan | str | os.PathLike[str] | None = None,
        residual: ResidualConfig | None = None,
        seed: int = 0,
        episode_steps: int | None = None,
        value_fn: ValueFn | None = None,
        selector_config: SelectorConfig | None = None,
        render_mode: str | None = None,
    ):
        self.residual = build_residual_env(
            task, 1, plan, residual, seed, episode_steps, value_fn, selector_config, render_mode
        )
        self.render_mode = render_mode
        self._seed = seed
        self.plan = self.residual.plan
        self.task = task
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.residual.control_dt)}
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, (self.residual.obs_dim,), np.float32
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.residual.action_dim,), np.float32)
        #: The new episode's first observation after an auto-reset in ``step`` and its info:
        #: what the next unseeded ``reset`` hands out.
        self._pending: tuple[Obs, dict[str, Any]] | None = None
        self._started = False
        self._needs_reset = True
        self._closed = False

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Obs, dict[str, Any]]:
        """The next episode's first observation. Unseeded after an episode ended in ``step``: the
        one the auto-reset already produced (no simulator call). Otherwise the simulator resets;
        with a seed, also the selector's sampling stream, so a seed fixes the whole episode start
        (the selector's learnt uncertainty scores still carry over). ``options`` is accepted and
        unused."""
        if self._closed:
            raise gym.error.ClosedEnvironmentError("reset() on a closed ResidualGymEnv")
        if seed is None and not self._started:
            seed = self._seed  # the constructor's seed makes an unseeded first reset reproducible
        self._started = True
        super().reset(seed=seed)
        self._needs_reset = False
        if seed is None and self._pending is not None:
            obs, info = self._pending
            self._pending = None
            return obs, info
        self._pending = None
        if seed is not None:
            self._reseed_selector(seed)
        obs_t, _ = self.residual.reset(seed=seed)
        return self._obs(obs_t), self._reset_info()

    def step(self, action: Action) -> tuple[Obs, SupportsFloat, bool, bool, dict[str, Any]]:
        """One control step of a = clip(a_p + λ a_re, -1, 1); at an episode's end the final
        observation, with the next episode's first kept for ``reset``."""
        if self._closed:
            raise gym.error.ClosedEnvironmentError("step() on a closed ResidualGymEnv")
        if self._needs_reset:
            raise gym.error.ResetNeeded(
                "call reset() before step(): the episode ended (or none started yet)"
            )
        residual = np.asarray(action, dtype=np.float32)
        if residual.size != self.residual.action_dim:
            raise InvalidOptionError(
                f"action must have {self.residual.action_dim} values, got shape {residual.shape}"
            )
        out = self.residual.step(torch.as_tensor(residual.reshape(1, -1)))
        terminated, truncated = bool(out.terminated[0]), bool(out.truncated[0])
        info = self._step_info(out)
        if terminated or truncated:
            self._pending = (self._obs(out.obs), self._reset_info())
            self._needs_reset = True
        return self._obs(out.final_obs), float(out.reward[0]), terminated, truncated, info

    # gymnasium types render() with an unbound TypeVar (RenderFrame) no concrete frame matches.
    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        """The current RGB frame (H, W, 3) with ``render_mode='rgb_array'``; None otherwise."""
        if self.render_mode is None:
            return None
        frame: NDArray[np.uint8] = self.residual.render()[0]
        return frame

    def close(self) -> None:
        """Close the simulator; safe to call twice."""
        if not self._closed:
            self._closed = True
            self.residual.close()

    # ------------------------------------------------------------------ helpers
    def _obs(self, obs: torch.Tensor) -> Obs:
        array: Obs = obs[0].detach().cpu().numpy().astype(np.float32, copy=True)
        return array

    def _chosen(self) -> NDArray[np.int64]:
        chosen: NDArray[np.int64] = self.residual.executor.chosen[0].cpu().numpy().astype(np.int64)
        return chosen

    def _reset_info(self) -> dict[str, Any]:
        return {"chosen": self._chosen(), "primitive": int(self.residual.executor.primitive[0])}

    def _step_info(self, out: StepResult) -> dict[str, Any]:
        chosen: NDArray[np.int64] = out.info["chosen"][0].cpu().numpy().astype(np.int64)
        return {
            "success": bool(out.final_state.success[0]),
            "is_success": bool(out.episode_success[0]),
            "primitive": int(out.info["primitive"][0]),
            "chosen": chosen,
        }


class ResidualVectorEnv(_SelectorControls, gym.vector.VectorEnv):
    """``num_envs`` LGRL residual envs sharing one selector and one critic, as a gymnasium 0.29
    ``VectorEnv`` (CPU: one worker process per env beyond the first, see :func:`make_env`).

    Prefer it to vectorising :class:`ResidualGymEnv` copies (e.g. SB3's ``SubprocVecEnv``): there
    every copy has its own selector, each learning from a fraction of the episodes, and a critic in
    the learner's process cannot score alternatives inside another process.

    Gymnasium 0.29's vector semantics, which are the batched env's own: an env whose episode ends
    is reset within ``step``; ``obs`` then holds its new episode's first observation, and
    ``info["final_observation"]`` / ``info["final_info"]`` (object arrays, masked by
    ``info["_final_observation"]``) the observation and info that ended the old one. Per-env info:
    ``success``, ``is_success``, ``primitive`` (N,) and ``chosen`` (N, P), each with its ``_key``
    mask. ``reset(seed=s)`` seeds env i with s + i.
    """

    def __init__(
        self,
        task: str,
        num_envs: int,
        plan: Plan | str | os.PathLike[str] | None = None,
        residual: ResidualConfig | None = None,
        seed: int = 0,
        episode_steps: int | None = None,
        value_fn: ValueFn | None = None,
        selector_config: SelectorConfig | None = None,
    ):
        self.residual = build_residual_env(
            task, num_envs, plan, residual, seed, episode_steps, value_fn, selector_config
        )
        single_obs = gym.spaces.Box(-np.inf, np.inf, (self.residual.obs_dim,), np.float32)
        single_action = gym.spaces.Box(-1.0, 1.0, (self.residual.action_dim,), np.float32)
        super().__init__(num_envs, single_obs, single_action)
        self.plan = self.residual.plan
        self.task = task
        self._seed = seed
        self._started = False

    def reset(
        self,
        *,
        seed: int | list[int] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset every env; env i gets seed s + i (a list must be such seeds, the batched env's
        only layout). The first unseeded reset uses the constructor's seed; ``options`` is
        accepted and unused."""
        if isinstance(seed, list):
            if not seed or seed != list(range(seed[0], seed[0] + self.num_envs)):
                raise InvalidOptionError(
                    f"seeds must be [s, s + 1, ..., s + {self.num_envs - 1}], got {seed}"
                )
            seed = seed[0]
        if seed is None and not self._started:
            seed = self._seed
        self._started = True
        if seed is not None:
            self._reseed_selector(seed)
        obs, _ = self.residual.reset(seed=seed)
        chosen = self.residual.executor.chosen.cpu().numpy().astype(np.int64)
        return _batch_obs(obs), {"chosen": chosen, "_chosen": np.ones(self.num_envs, bool)}

    # gymnasium 0.29's VectorEnv inherits Env's scalar step types and returns batches anyway.
    def step(  # type: ignore[override]
        self, actions: NDArray[np.float32]
    ) -> tuple[
        NDArray[np.float32],
        NDArray[np.float32],
        NDArray[np.bool_],
        NDArray[np.bool_],
        dict[str, Any],
    ]:
        """One control step of every env; see the class docstring for what a finished env gives."""
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        residual = np.asarray(actions, dtype=np.float32)
        expected = (self.num_envs, self.residual.action_dim)
        if residual.shape != expected:
            raise InvalidOptionError(f"actions must be {expected}, got {residual.shape}")
        out = self.residual.step(torch.as_tensor(residual))
        success = out.final_state.success.cpu()
        ever = out.episode_success.cpu()
        done = out.done.cpu()
        everyone = np.ones(self.num_envs, bool)
        info: dict[str, Any] = {
            "success": success.numpy(),
            "is_success": ever.numpy(),
            "primitive": out.info["primitive"].cpu().numpy().astype(np.int64),
            "chosen": out.info["chosen"].cpu().numpy().astype(np.int64),
        }
        info.update({f"_{key}": everyone for key in list(info)})
        if done.any():
            final_obs = _batch_obs(out.final_obs)
            finals = np.full(self.num_envs, None, dtype=object)
            final_infos = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done.numpy()):
                finals[i] = final_obs[i]
                final_infos[i] = {key: info[key][i] for key in ("success", "is_success", "chosen")}
            info.update(
                final_observation=finals,
                _final_observation=done.numpy(),
                final_info=final_infos,
                _final_info=done.numpy(),
            )
        return (
            _batch_obs(out.obs),
            out.reward.cpu().numpy().astype(np.float32),
            out.terminated.cpu().numpy(),
            out.truncated.cpu().numpy(),
            info,
        )

    def close_extras(self, **kwargs: Any) -> None:
        """Close the simulators (gymnasium's ``close`` calls this once)."""
        self.residual.close()


def _batch_obs(obs: torch.Tensor) -> NDArray[np.float32]:
    array: NDArray[np.float32] = obs.detach().cpu().numpy().astype(np.float32, copy=True)
    return array


def sb3_critic_value_fn(model: TD3 | SAC) -> ValueFn:
    """Q1(s, actor(s)) of an SB3 TD3 / DDPG / SAC model (SAC's actor taken deterministically),
    the value LGRL's own TD3 gives the selector (eq. 7).

    The model is looked up at every call, so the critic keeps improving as the model learns (and
    follows ``model.set_parameters``). Observations are normalised first when the model trains
    through a ``VecNormalize``, since its critic only knows normalised inputs.
    """
    from stable_baselines3.sac.policies import Actor as SACActor

    if not hasattr(model, "critic") or not hasattr(model, "actor"):
        raise InvalidOptionError(
            f"attach_sb3_critic needs an SB3 model with an actor and a Q critic (TD3, DDPG, SAC), "
            f"got {type(model).__name__}"
        )

    def value(obs: torch.Tensor) -> torch.Tensor:
        device = obs.device
        vec_normalize = model.get_vec_normalize_env()
        if vec_normalize is not None:
            normalized = cast(NDArray[np.float32], vec_normalize.normalize_obs(obs.cpu().numpy()))
            obs = torch.as_tensor(normalized)
        x = obs.to(model.device, torch.float32)
        with torch.no_grad():
            actor = model.actor
            action = actor(x, deterministic=True) if isinstance(actor, SACActor) else actor(x)
            q = model.critic.q1_forward(x, action)
        return q.reshape(-1).to(device)

    return value


def attach_sb3_critic(
    env: gym.Env[Any, Any], model: TD3 | SAC
) -> ResidualGymEnv | ResidualVectorEnv:
    """Let ``model``'s critic score the alternatives of ``env`` (a :class:`ResidualGymEnv` or
    :class:`ResidualVectorEnv`, or a wrapper of one) from now on; returns the unwrapped env."""
    inner = env.unwrapped
    if not isinstance(inner, ResidualGymEnv | ResidualVectorEnv):
        raise InvalidOptionError(
            "attach_sb3_critic needs a ResidualGymEnv or ResidualVectorEnv (or a wrapper of one), "
            f"got {type(inner).__name__}"
        )
    inner.value_fn = sb3_critic_value_fn(model)
    return inner
