"""Tunables of the plan executor; a task profile sets them per task (:mod:`lgrl.envs.profile`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lgrl.control import EEDeltaPoseMapping
from lgrl.primitives.base import Tolerances
from lgrl.primitives.pd import PDGains


@dataclass(frozen=True)
class ExecutorConfig:
    """Shared end tests, PD gains, the controller's tracking fractions, and each primitive's own
    parameters by primitive name (fields of its ``params_type``; unset ones keep its defaults)."""

    tolerances: Tolerances = field(default_factory=Tolerances)
    gains: PDGains = field(default_factory=PDGains)
    #: Steady-state fraction of a commanded per-step delta the EE achieves (see
    #: :class:`lgrl.control.EEDeltaPoseMapping`; measured on PickCube with the Panda).
    position_tracking: float = 0.30
    rotation_tracking: float = 0.39
    #: e.g. ``{"transport": {"pre_insert_distance": 0.16}}``.
    primitive_params: dict[str, dict[str, float]] = field(default_factory=dict)

    def mapping(self, control_dt: float) -> EEDeltaPoseMapping:
        """The velocity <-> action mapping with these tracking fractions, over the env's control
        period (``BatchedEnv.control_dt``)."""
        return EEDeltaPoseMapping(control_dt, self.position_tracking, self.rotation_tracking)
