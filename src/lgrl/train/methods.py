"""The methods ``lgrl train --method`` offers: LGRL and the baselines of the paper's Fig. 3.

Each method is one registered object that says everything that differs between methods, so the
config, the trainer, the benchmark and the CLI read it and never compare method names:

- how it changes the learner's settings (:meth:`Method.tune`): initialisation, warm-up, penalties;
- the env it trains in: whether the policy is a residual over the plan's base policy (with the
  affordance selector), the reward ManiSkill returns, whether success ends a training episode,
  and any reward wrapper (:meth:`Method.wrap_env`);
- what the agent needs before training (:meth:`Method.prepare_agent`): RLPD's demonstrations.

The methods:

- ``lgrl``: the residual over the LLM plan's base policy, its intrinsic rewards and the affordance
  selector (TD3, PPO or SAC), with the residual's own settings (the learners' defaults).
- ``sparse``: the env's success reward only, the policy acting alone from scratch.
- ``dense``: ManiSkill's normalized dense reward, written by the task's authors: the paper's
  "oracle" reward.
- ``text2reward``: a dense reward written by an LLM (or the shipped reference file), run in the
  sandbox (Xie et al., 2024, zero-shot).
- ``rlpd``: SAC with an ensemble of LayerNorm critics, a high update-to-data ratio and each batch
  half demonstrations (Ball et al., 2023), on the sparse reward.

Every method is compared with the same LLM-only line: the plan's base policy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, TypeVar

from lgrl.errors import InvalidOptionError
from lgrl.robot import PANDA

if TYPE_CHECKING:
    from lgrl.envs.batched import BatchedEnv
    from lgrl.rl.base import Agent
    from lgrl.rl.ppo import PPOConfig
    from lgrl.rl.sac import SACConfig
    from lgrl.rl.td3 import TD3Config

    AlgoConfig = TypeVar("AlgoConfig", TD3Config, PPOConfig, SACConfig)
else:
    AlgoConfig = TypeVar("AlgoConfig")

#: Learner settings by algorithm name: field of the algorithm's config -> value.
Settings = Mapping[str, Mapping[str, Any]]


def _frozen(settings: dict[str, dict[str, Any]]) -> Settings:
    return MappingProxyType({algo: MappingProxyType(s) for algo, s in settings.items()})


@dataclass(frozen=True)
class RunContext:
    """What a method's env and agent hooks may read of the run (not the whole config, so a
    method cannot reach into another's settings)."""

    task: str
    seed: int
    episode_steps: int
    demos: str | None
    reward_file: str | None


@dataclass(frozen=True)
class Method:
    """A method of Fig. 3: its name, learners, env and learner settings (see the module doc)."""

    name: str
    #: Algorithms it can train with; the first is the default.
    algos: tuple[str, ...]
    #: How plots and results name a run, from the algorithm's name in capitals.
    label: str
    #: Whether the policy is a residual over the plan's base policy (with the selector).
    residual: bool = False
    #: The reward the env itself returns (ManiSkill's ``reward_mode``) for non-residual methods.
    reward_mode: str = "sparse"
    #: Train through success instead of ending the episode there (the critic bootstraps past
    #: it); evaluation still counts success at any step.
    bootstrap_through_success: bool = False
    #: Needs a demonstration file (``--demos``).
    needs_demos: bool = False
    #: Reads a reward code file (``--reward-file``; the task's shipped reward without one).
    reads_reward_file: bool = False
    #: Default update-to-data ratio of its off-policy learner (None: the learner's own, 1).
    default_utd: float | None = None
    #: What it changes in each learner's config, by algorithm (the learners' defaults are the
    #: residual's settings); ``lgrl train --dry-run`` shows the result.
    settings: Settings = field(default_factory=lambda: _frozen({}))

    def run_label(self, algo: str) -> str:
        return self.label.format(algo=algo.upper())

    def check_algo(self, algo: str) -> None:
        if algo not in self.algos:
            raise InvalidOptionError(
                f"--method {self.name} trains with --algo {' or '.join(self.algos)}, not {algo}"
            )

    def check_inputs(self, demos: str | None, reward_file: str | None) -> None:
        """Refuse a demonstration or reward file this method would not read: a run that ignores
        a file its user gave is a silent mistake."""
        for flag, given, reads in (
            ("--demos", demos, "needs_demos"),
            ("--reward-file", reward_file, "reads_reward_file"),
        ):
            if given is not None and not getattr(self, reads):
                readers = " or ".join(m.name for m in METHODS.values() if getattr(m, reads))
                raise InvalidOptionError(
                    f"--method {self.name} does not read {flag} (it goes with --method {readers})"
                )

    def tune(self, algo: str, config: AlgoConfig) -> AlgoConfig:
        """``config`` (the settings of learner ``algo``, its UTD ratio already resolved) with this
        method's settings applied."""
        return dataclasses.replace(config, **self.settings.get(algo, {}))

    def wrap_env(self, base: BatchedEnv, run: RunContext) -> BatchedEnv:
        """The training env over the task env (non-residual methods; the residual env is built
        by the trainer, which owns the selector)."""
        return base

    def prepare_agent(self, agent: Agent, base: BatchedEnv, run: RunContext) -> None:
        """Give the agent what it needs before the first step (demonstrations, ...)."""

    def check_files(self, run: RunContext) -> None:
        """Read and check the files this method trains from, without an env (``lgrl train
        --dry-run``; a real run reads them in :meth:`wrap_env` and :meth:`prepare_agent`)."""


#: From-scratch learners as their references run them. The discount, exploration noise, buffer,
#: batch and learning starts stay the LGRL reference's TD3 settings, as the paper trains its
#: baselines.
FROM_SCRATCH: Settings = _frozen(
    {
        # TD3, Fujimoto et al. (2018), the authors' implementation: PyTorch's default
        # initialisation, uniform random actions for the first ``learning_starts`` steps
        # (``start_timesteps``), the plain -Q actor loss, actor learning rate 3e-4; no residual
        # penalty, no actor warm-up, no gate against a base action, white exploration noise only.
        "td3": {
            "zero_init_actor": False,
            "uniform_warmup": True,
            "scale_free_actor_loss": False,
            "residual_penalty": 0.0,
            "actor_warmup_updates": 0,
            "actor_lr": 3e-4,
            "gate_residual": False,
            "episode_noise": 0.0,
        },
        # SAC, Haarnoja et al. (2018) as CleanRL's sac_continuous_action runs it: default
        # initialisation of the mean head, uniform random actions before ``learning_starts``,
        # no actor warm-up.
        "sac": {"zero_init_mean": False, "uniform_warmup": True, "actor_warmup_updates": 0},
        # PPO, Schulman et al. (2017) as ManiSkill's PPO baseline runs it: initial log-std -0.5
        # (its ``actor_logstd``), no residual penalty, no value-only warm-up.
        "ppo": {"residual_penalty": 0.0, "value_warmup_updates": 0, "log_std_init": -0.5},
    }
)

#: RLPD's update-to-data ratio here: critic updates per collected transition. The paper uses 20;
#: on 2 CPU cores every update of 10 critics is the run's main cost, so the default is lower and
#: ``--utd`` sets it (the benchmark states the one it used).
RLPD_UTD = 4.0

#: RLPD (Ball et al., 2023, its sparse-reward configs, as ManiSkill's RLPD baseline runs them):
#: SAC from scratch with 10 LayerNorm critics, the target the min over a random 2, the actor on the
#: ensemble's mean, half of every batch from the demonstrations, no entropy term in the critic
#: target (``backup_entropy`` off), target entropy -|A|/2 and the actor once per UTD critic
#: updates (:meth:`RLPD.tune`). (The other learners' sections are the from-scratch ones, so no
#: part of an RLPD config is a residual's.)
RLPD_SAC: Settings = _frozen(
    {
        **{algo: dict(settings) for algo, settings in FROM_SCRATCH.items()},
        "sac": {
            **FROM_SCRATCH["sac"],
            "num_critics": 10,
            "critic_subset": 2,
            "critic_layer_norm": True,
            "actor_q": "mean",
            "offline_ratio": 0.5,
            "backup_entropy": False,
            "target_entropy": -PANDA.action_dim / 2.0,
        },
    }
)


@dataclass(frozen=True)
class Text2Reward(Method):
    """From scratch on a reward written as code by an LLM, run in the sandbox."""

    def wrap_env(self, base: BatchedEnv, run: RunContext) -> BatchedEnv:
        """The task env with its reward computed by the reward file, in the sandbox (the shipped
        reference reward unless ``--reward-file``); the sandbox child closes with the env."""
        from lgrl.envs.rewarded import RewardedEnv
        from lgrl.text2reward import EnvAbstraction, RewardFunction, load_reward

        code = load_reward(run.task, run.reward_file)
        reward = RewardFunction(code.source, EnvAbstraction(base.adapter))
        reward.start()  # a reward that cannot start fails here, before any training
        return RewardedEnv(base, reward, on_close=reward.close)

    def check_files(self, run: RunContext) -> None:
        from lgrl.text2reward import load_reward

        load_reward(run.task, run.reward_file)


@dataclass(frozen=True)
class RLPD(Method):
    """RLPD: SAC from scratch (:data:`RLPD_SAC`) whose every batch is half demonstrations."""

    def tune(self, algo: str, config: AlgoConfig) -> AlgoConfig:
        """:data:`RLPD_SAC`, and the actor and temperature updated once per collected transition,
        after its ``utd_ratio`` critic updates, as RLPD's reference implementation (Ball et al.,
        2023) does: each env step, UTD critic updates, then one of the actor and temperature."""
        from lgrl.rl.sac import SACConfig

        config = super().tune(algo, config)
        if not isinstance(config, SACConfig):
            return config
        actor_cadence: dict[str, Any] = {"policy_delay": max(1, round(config.utd_ratio))}
        return dataclasses.replace(config, **actor_cadence)

    def _demo_file(self, run: RunContext) -> str:
        if run.demos is None:
            raise InvalidOptionError(
                f"--method {self.name} needs --demos FILE; make one with "
                f"`lgrl demos {run.task} --n 10 --out FILE`"
            )
        return run.demos

    def check_files(self, run: RunContext) -> None:
        from lgrl.demos.storage import load_demos

        load_demos(self._demo_file(run), task=run.task)

    def prepare_agent(self, agent: Agent, base: BatchedEnv, run: RunContext) -> None:
        """The offline half: the demonstrations that fit the episode, checked against this env."""
        from lgrl.demos.buffer import demo_replay_buffer
        from lgrl.demos.storage import load_demos, within_horizon
        from lgrl.rl.sac import SACAgent

        assert isinstance(agent, SACAgent)  # check_algo allows sac only
        path = self._demo_file(run)
        demos = load_demos(path, task=run.task, obs_dim=base.obs_dim, action_dim=agent.act_dim)
        demos = within_horizon(demos, run.episode_steps, path)
        agent.set_offline_buffer(demo_replay_buffer(demos, "sparse", agent.device, run.seed))


_ALL = ("td3", "ppo", "sac")

#: Every method, by name: the one list the CLI, the config, the trainer and the benchmark read.
METHODS: dict[str, Method] = {}


def register_method(method: Method, replace: bool = False) -> Method:
    """Add ``method`` to :data:`METHODS`; an existing name is refused unless ``replace``."""
    if method.name in METHODS and not replace:
        raise InvalidOptionError(
            f"a method named {method.name!r} is already registered; pick another name "
            "(or pass replace=True on purpose)"
        )
    METHODS[method.name] = method
    return method


for _method in (
    Method("lgrl", _ALL, "LGRL-{algo}", residual=True),
    Method("sparse", _ALL, "{algo}-sparse", settings=FROM_SCRATCH),
    # ManiSkill's dense-reward baselines and Text2Reward train without success termination.
    Method(
        "dense",
        _ALL,
        "{algo}-dense",
        reward_mode="normalized_dense",
        bootstrap_through_success=True,
        settings=FROM_SCRATCH,
    ),
    Text2Reward(
        "text2reward",
        _ALL,
        "Text2Reward-{algo}",
        bootstrap_through_success=True,
        reads_reward_file=True,
        settings=FROM_SCRATCH,
    ),
    RLPD("rlpd", ("sac",), "RLPD", needs_demos=True, default_utd=RLPD_UTD, settings=RLPD_SAC),
):
    register_method(_method)


def get_method(name: str) -> Method:
    if name not in METHODS:
        raise InvalidOptionError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    return METHODS[name]


def method_names() -> list[str]:
    return list(METHODS)
