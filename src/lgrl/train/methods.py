"""The methods ``lgrl train --method`` offers: LGRL and the baselines of the paper's Fig. 3.

One home for what differs between them, so the training loop stays one loop:

- ``lgrl``: the residual over the LLM plan's base policy, its intrinsic rewards and the affordance
  selector (TD3, PPO or SAC).
- ``sparse``: the env's success reward only, the policy acting alone (no base policy).
- ``dense``: ManiSkill's normalized dense reward, written by the task's authors: the paper's
  "oracle" reward.
- ``text2reward``: a dense reward written by an LLM (or the shipped reference file), run in the
  sandbox.
- ``rlpd``: SAC with an ensemble of LayerNorm critics, a high update-to-data ratio and each batch
  half demonstrations (Ball et al., 2023), on the sparse reward.

Every method is compared with the same LLM-only line: the plan's base policy.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from lgrl.rl.sac import SACConfig


@dataclass(frozen=True)
class Method:
    name: str
    #: Whether the policy is a residual over the plan's base policy (with the selector).
    residual: bool
    #: The reward the env itself returns (ManiSkill's ``reward_mode``) for non-residual methods.
    reward_mode: str
    #: Algorithms it can train with; the first is the default.
    algos: tuple[str, ...]
    #: How plots and results name a run, from the algorithm's name in capitals.
    label: str

    def run_label(self, algo: str) -> str:
        return self.label.format(algo=algo.upper())


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("lgrl", True, "sparse", ("td3", "ppo", "sac"), "LGRL-{algo}"),
        Method("sparse", False, "sparse", ("td3", "ppo", "sac"), "{algo}-sparse"),
        Method("dense", False, "normalized_dense", ("td3", "ppo", "sac"), "{algo}-dense"),
        Method("text2reward", False, "sparse", ("td3", "ppo", "sac"), "Text2Reward-{algo}"),
        Method("rlpd", False, "sparse", ("sac",), "RLPD"),
    )
}


def get_method(name: str) -> Method:
    from lgrl.errors import InvalidOptionError

    if name not in METHODS:
        raise InvalidOptionError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    return METHODS[name]


#: RLPD's update-to-data ratio here: critic updates per collected transition. The paper uses 20;
#: on 2 CPU cores every update of 10 critics is the run's main cost, so the default is lower and
#: ``--utd`` sets it (the benchmark states the one it used).
RLPD_UTD = 4.0


def rlpd_sac(base: SACConfig, utd_ratio: float | None) -> SACConfig:
    """RLPD's settings over ``base``: 10 LayerNorm critics, min over a random 2 for the target,
    the ensemble's mean for the actor, half of every batch from the demonstrations, random
    actions before learning starts (no base policy to start from)."""
    return dataclasses.replace(
        base,
        num_critics=10,
        critic_subset=2,
        critic_layer_norm=True,
        actor_q="mean",
        offline_ratio=0.5,
        uniform_warmup=True,
        zero_init_mean=False,
        utd_ratio=RLPD_UTD if utd_ratio is None else utd_ratio,
    )
