"""Deterministic evaluation of an LGRL agent, or of the LLM-only base policy (zero residual)."""

from __future__ import annotations

import torch

from lgrl.envs.batched import BatchedEnv, make_env
from lgrl.planning.plan import Plan
from lgrl.residual.config import ResidualConfig
from lgrl.residual.env import ResidualEnv
from lgrl.rl.base import Agent
from lgrl.rollout import RolloutResult, run_episodes
from lgrl.selector import AffordanceSelector
from lgrl.train.stopping import StopRequest


def make_eval_env(
    task: str,
    plan: Plan,
    episode_steps: int,
    residual: ResidualConfig,
    agent: Agent | None,
    num_envs: int = 1,
    render: bool = False,
    seed: int = 0,
    selector: AffordanceSelector | None = None,
) -> ResidualEnv:
    """An env for evaluating ``agent`` with the selector's evaluation rule (``selector``: the
    training run's; see :meth:`AffordanceSelector.select_for_evaluation`). With ``agent=None``
    (LLM-only) alternatives are drawn uniformly: the LLM states no preference between them and
    nothing has been learned. ``attach_agent`` sets the agent later."""
    base = make_env(
        task, num_envs, max_episode_steps=episode_steps, render_mode="rgb_array" if render else None
    )
    env = ResidualEnv(base, plan, residual, selection="uniform", seed=seed)
    if agent is not None:
        attach_agent(env, agent, selector)
    return env


def attach_agent(
    env: ResidualEnv, agent: Agent, selector: AffordanceSelector | None = None
) -> None:
    """Let ``agent``'s critic choose alternatives from now on, by the evaluation rule of
    ``selector`` (the training run's, which holds the outcomes the rule checks)."""
    env.value_fn = agent.value
    if selector is not None:
        env.selector = selector
    env.selection = "evaluate"


def evaluate(
    env: BatchedEnv,
    agent: Agent | None,
    episodes: int,
    seed: int,
    record_frames: bool = False,
    stop: StopRequest | None = None,
) -> RolloutResult:
    """Run ``episodes`` deterministic episodes; zero residual when ``agent`` is None (on the
    residual env: the LLM-only policy). With ``stop``, a stop signal ends it at the next step
    (:class:`~lgrl.train.stopping.StopAsked`): fifty episodes take minutes."""
    if isinstance(env, ResidualEnv):
        env.restart_draws()

    def policy(obs: torch.Tensor, state: object) -> torch.Tensor:
        if stop is not None:
            stop.check()
        if agent is None:
            return torch.zeros(obs.shape[0], env.action_dim, device=obs.device)
        with torch.no_grad():
            return agent.act(obs, deterministic=True)

    return run_episodes(env, policy, episodes, seed=seed, record_frames=record_frames)
