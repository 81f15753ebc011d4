"""``TrainConfig``: one dataclass for ``lgrl train``; saved as ``config.json`` in every run."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

from lgrl.residual.config import ResidualConfig
from lgrl.residual.rewards import RewardConfig
from lgrl.rl.ppo import PPOConfig
from lgrl.rl.sac import SACConfig
from lgrl.rl.td3 import TD3Config
from lgrl.selector import SelectorConfig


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
    """Plan file; default = the shipped plan of the task."""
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
    """Off-policy critic updates per collected transition; default: the learner's own (1), RLPD's
    ``lgrl.train.methods.RLPD_UTD``. Resolved into ``td3`` / ``sac``."""
    demos: str | None = None
    """Demonstration file (``lgrl demos``) for RLPD."""
    reward_file: str | None = None
    """Text2Reward reward file; default: the task's shipped reference reward."""
    residual: ResidualConfig | None = None
    """The residual MDP (λ, rewards, executor); default = the task profile's. Saved resolved."""
    selector: SelectorConfig = field(default_factory=SelectorConfig)
    discount: float | None = None
    """The learner's discount γ; default: the task profile's, else the learner's own (TD3 0.95,
    PPO 0.99). Resolved into ``td3.gamma`` / ``ppo.gamma``."""
    task_modules: list[str] = field(default_factory=list)
    """Task files (``--task-module``) the task comes from; loaded again on resume and eval."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def resolved(self) -> TrainConfig:
        """A copy with every task-dependent default filled in from the task's profile."""
        from lgrl.envs.registry import get_adapter
        from lgrl.errors import InvalidOptionError
        from lgrl.train.methods import get_method, rlpd_sac

        profile = get_adapter(self.task).profile()
        residual = self.residual
        if residual is None:
            residual = profile.residual
            if self.algo == "ppo":
                # The reference's on-policy success bonus: 10 + 3 x remaining steps (SPEC §2).
                bonus = RewardConfig(success_bonus=10.0, bonus_per_remaining_step=3.0)
                residual = dataclasses.replace(residual, reward=bonus)
        method = get_method(self.method)
        if self.algo not in method.algos:
            raise InvalidOptionError(
                f"--method {method.name} trains with --algo {' or '.join(method.algos)}, "
                f"not {self.algo}"
            )
        discount = self.discount if self.discount is not None else profile.discount
        td3, ppo, sac = self.td3, self.ppo, self.sac
        if discount is not None:
            if not 0.0 < discount < 1.0:
                raise InvalidOptionError(f"discount must be in (0, 1), got {discount}")
            td3 = dataclasses.replace(td3, gamma=discount)
            ppo = dataclasses.replace(ppo, gamma=discount)
            sac = dataclasses.replace(sac, gamma=discount)
        if self.utd_ratio is not None and self.utd_ratio <= 0:
            raise InvalidOptionError(f"--utd must be > 0, got {self.utd_ratio}")
        if method.name == "rlpd":
            sac = rlpd_sac(sac, self.utd_ratio)
        elif not method.residual:  # a plain policy: random actions first, no zero residual
            sac = dataclasses.replace(sac, uniform_warmup=True, zero_init_mean=False)
        if self.utd_ratio is not None:
            td3 = dataclasses.replace(td3, utd_ratio=self.utd_ratio)
            sac = dataclasses.replace(sac, utd_ratio=self.utd_ratio)
        return dataclasses.replace(
            self,
            residual=residual,
            episode_steps=self.episode_steps or profile.episode_steps,
            discount=discount,
            td3=td3,
            ppo=ppo,
            sac=sac,
            utd_ratio=sac.utd_ratio if method.name == "rlpd" else self.utd_ratio,
        )


def config_from_dict(data: dict[str, Any]) -> TrainConfig:
    """Rebuild a saved config (JSON lists become tuples where the dataclass says so)."""
    import dacite

    return dacite.from_dict(TrainConfig, data, config=dacite.Config(cast=[tuple], strict=True))
