"""Task profiles: what is tuned per task, over documented defaults.

An adapter's :meth:`~lgrl.envs.adapters.TaskAdapter.profile` returns one. Everything in it has a
default that suits a tabletop pick-and-place (:class:`~lgrl.residual.config.ResidualConfig`,
:class:`~lgrl.primitives.config.ExecutorConfig` and each primitive's parameters); a task overrides
only what it must, e.g. PegInsertionSide's pre-insert distance (deeper than its hole) and its
3 mm insertion gate. A training run records the profile it used in its ``config.json``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from lgrl.residual.config import ResidualConfig


@dataclass(frozen=True)
class TaskProfile:
    #: Control steps per episode (the LGRL reference's length where it has one).
    episode_steps: int
    #: λ and its shrink radius, rewards, executor tolerances, tracking fractions and primitive
    #: parameters (approach / pre-insert distances, insertion gates, ...).
    residual: ResidualConfig = field(default_factory=ResidualConfig)
    #: The learner's discount γ, or None for the learner's own default (TD3 0.95, PPO 0.99). A
    #: long task whose choices pay off many steps later needs a horizon 1 / (1 - γ) of that order:
    #: with γ = 0.95 (about 20 steps) the critic scoring a grasp at the start of a 150-step episode
    #: sees only the grasp's own reward, not whether the placement it leads to can succeed.
    discount: float | None = None

    def __post_init__(self) -> None:
        if self.episode_steps < 1:
            raise ValueError(f"episode_steps must be >= 1, got {self.episode_steps}")
        if self.discount is not None and not 0.0 < self.discount < 1.0:
            raise ValueError(f"discount must be in (0, 1), got {self.discount}")


def profile_with(
    episode_steps: int,
    primitive_params: dict[str, dict[str, Any]] | None = None,
    discount: float | None = None,
    **residual: Any,
) -> TaskProfile:
    """A profile over the defaults: ``primitive_params`` and ``ResidualConfig`` fields by name."""
    base = ResidualConfig(**residual)
    executor = dataclasses.replace(base.executor, primitive_params=dict(primitive_params or {}))
    return TaskProfile(episode_steps, dataclasses.replace(base, executor=executor), discount)
