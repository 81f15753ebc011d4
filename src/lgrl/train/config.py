"""``TrainConfig``: one dataclass for ``lgrl train``; saved as ``config.json`` in every run."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

from lgrl.residual.config import ResidualConfig, ResidualMode
from lgrl.residual.rewards import RewardConfig
from lgrl.rl.ppo import PPOConfig
from lgrl.rl.sac import SACConfig
from lgrl.rl.td3 import TD3Config
from lgrl.selector import SelectorConfig

AlgoConfig = TypeVar("AlgoConfig", TD3Config, PPOConfig, SACConfig)


@dataclass
class TrainConfig:
    task: str = "PickCube-v1"
    """Task id (see ``lgrl tasks``)."""
    method: str = "lgrl"
    """LGRL or a baseline (see :mod:`lgrl.train.methods`)."""
    algo: Literal["td3", "ppo", "sac"] = "td3"
    """Learner (the residual's for LGRL, the whole policy's for the baselines)."""
    total_steps: int = 15_000
    """Environment steps to train for, summed over envs."""
    num_envs: int = 2
    """Parallel envs (CPU: one worker process each)."""
    backend: Literal["cpu", "gpu"] = "cpu"
    """Simulator backend."""
    seed: int = 0
    """Seed of everything: envs, networks, exploration, selector."""
    episode_steps: int | None = None
    """Control steps per episode; default = the task profile's (the LGRL reference's length)."""
    plan: str | None = None
    """Plan file; default = the task's plan in ``plan_set``."""
    plan_set: str = "reference"
    """Shipped plan set the plan comes from when ``plan`` is None: ``reference`` or ``gpt4o``
    (``lgrl.planning.plan_sets.PLAN_SETS``)."""
    eval_every: int = 2_500
    """Evaluate every this many env steps (and at step 0, and at the end)."""
    eval_episodes: int = 20
    """Episodes per periodic evaluation (the final one uses ``final_eval_episodes``)."""
    final_eval_episodes: int = 50
    """Episodes of the final evaluation."""
    checkpoint_every: int = 2_500
    """Write ``checkpoints/last.pt`` every this many env steps."""
    save_buffer: bool = False
    """Also checkpoint the replay buffer (large; makes ``--resume`` exact for TD3)."""
    video_episodes: int = 1
    """Episodes recorded to ``videos/final.mp4`` after training (0 = none)."""
    torch_threads: int = 1
    """Intra-op threads for the learner; the simulator workers use the other cores."""
    td3: TD3Config = field(default_factory=TD3Config)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    utd_ratio: float | None = None
    """Off-policy critic updates per collected transition; default: the method's
    (``Method.default_utd``: RLPD's ``lgrl.train.methods.RLPD_UTD``), else the learner's own (1).
    Resolved into ``td3`` / ``sac``."""
    demos: str | None = None
    """Demonstration file (``lgrl demos``) for RLPD."""
    reward_file: str | None = None
    """Text2Reward reward file; default: the task's shipped reference reward."""
    residual: ResidualConfig | None = None
    """The residual MDP (λ, rewards, executor); default = the task profile's for LGRL, none for a
    baseline (its policy acts alone). Saved resolved."""
    residual_mode: ResidualMode | None = None
    """LGRL's residual: ``goal`` (a bounded correction of the target the base controller
    tracks) or ``action`` (the paper's a = a_p + λ·a_re); default: the task profile's (goal).
    Resolved into ``residual.mode``."""
    selector: SelectorConfig = field(default_factory=SelectorConfig)
    normalize_obs: bool | None = None
    """Normalise observations by running mean/std; default: the learner's own (PPO on, TD3 and
    SAC off). Resolved into ``td3`` / ``ppo`` / ``sac``."""
    discount: float | None = None
    """The learner's discount γ; default: the task profile's, else the learner's own (TD3 0.95,
    PPO 0.99, SAC 0.99). Resolved into ``td3.gamma`` / ``ppo.gamma`` / ``sac.gamma``."""
    task_modules: list[str] = field(default_factory=list)
    """Task files (``--task-module``) the task comes from; loaded again on resume and eval."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def resolved(self) -> TrainConfig:
        """A copy with every task- and method-dependent default filled in: the task profile's
        length, residual and discount, then the method's learner settings
        (:meth:`lgrl.train.methods.Method.tune`), then the options given explicitly."""
        from lgrl.algorithms import get_algorithm
        from lgrl.envs.registry import get_adapter
        from lgrl.errors import InvalidOptionError
        from lgrl.train.methods import get_method

        profile = get_adapter(self.task).profile()
        method = get_method(self.method)
        algorithm = get_algorithm(self.algo)  # an unknown --algo fails here, in one line
        method.check_algo(self.algo)
        residual = self.residual
        if residual is None and method.residual:
            residual = profile.residual
            if not algorithm.off_policy:
                residual = dataclasses.replace(residual, reward=on_policy_reward(residual.reward))
        if self.residual_mode is not None:
            if residual is None:
                raise InvalidOptionError(
                    f"--residual sets LGRL's residual; --method {self.method} has none: drop it"
                )
            residual = dataclasses.replace(residual, mode=self.residual_mode)
        discount = self.discount if self.discount is not None else profile.discount
        if discount is not None and not 0.0 < discount < 1.0:
            raise InvalidOptionError(f"discount must be in (0, 1), got {discount}")
        if self.utd_ratio is not None and self.utd_ratio <= 0:
            raise InvalidOptionError(f"--utd must be > 0, got {self.utd_ratio}")
        if self.utd_ratio is not None and not algorithm.off_policy:
            raise InvalidOptionError(
                f"--utd sets an off-policy learner's updates per transition; {self.algo} has "
                "none: drop --utd or choose --algo td3 or sac"
            )
        utd = self.utd_ratio if self.utd_ratio is not None else method.default_utd

        def tuned(algo: str, config: AlgoConfig) -> AlgoConfig:
            # The UTD ratio first: a method may tie other settings to it (RLPD's actor cadence).
            if utd is not None and not isinstance(config, PPOConfig):  # PPO has no UTD ratio
                config = dataclasses.replace(config, utd_ratio=utd)
            config = method.tune(algo, config)
            if discount is not None:
                config = dataclasses.replace(config, gamma=discount)
            if self.normalize_obs is not None:
                config = dataclasses.replace(config, normalize_obs=self.normalize_obs)
            return config

        return dataclasses.replace(
            self,
            residual=residual,
            episode_steps=self.episode_steps or profile.episode_steps,
            discount=discount,
            td3=residual_exploration(residual, tuned("td3", self.td3)),
            ppo=tuned("ppo", self.ppo),
            sac=tuned("sac", self.sac),
            utd_ratio=utd,
            residual_mode=residual.mode if residual is not None else None,
        )

    def algo_config(self) -> TD3Config | PPOConfig | SACConfig:
        """The settings of the learner this run trains with (``td3``, ``ppo`` or ``sac``)."""
        config: TD3Config | PPOConfig | SACConfig = getattr(self, self.algo)
        return config


def residual_exploration(residual: ResidualConfig | None, td3: TD3Config) -> TD3Config:
    """TD3's exploration noise for the residual's mode: a goal residual's own white and held
    noise (``ResidualConfig.goal_noise`` and ``goal_episode_noise*``, in units of its reach);
    the action residual keeps TD3's (the reference's white 0.2). PPO and SAC explore with their
    own stochastic policies; a baseline (no residual) keeps its own."""
    if residual is None or residual.mode != "goal":
        return td3
    return dataclasses.replace(
        td3,
        exploration_noise=residual.goal_noise,
        episode_noise=residual.goal_episode_noise,
        episode_noise_fraction=residual.goal_episode_noise_fraction,
    )


def on_policy_reward(reward: RewardConfig) -> RewardConfig:
    """The LGRL reference's on-policy success bonus, 10 + 3 x remaining steps, over the task's
    reward: only the bonus changes, so the task's weights stay, and a task that set its own
    success bonus (PutBoxInCupboard's 500) keeps it, with the per-step part added."""
    default_bonus = RewardConfig().success_bonus
    bonus = 10.0 if reward.success_bonus == default_bonus else reward.success_bonus
    return dataclasses.replace(reward, success_bonus=bonus, bonus_per_remaining_step=3.0)


def config_from_dict(data: dict[str, Any]) -> TrainConfig:
    """Rebuild a saved config (JSON lists become tuples where the dataclass says so)."""
    import dacite

    residual = data.get("residual")
    if isinstance(residual, dict) and "mode" not in residual:
        # Runs saved before the goal residual existed trained the action residual.
        data = {**data, "residual": {**residual, "mode": "action"}}
    return dacite.from_dict(TrainConfig, data, config=dacite.Config(cast=[tuple], strict=True))
