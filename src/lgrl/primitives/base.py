"""What a primitive is: the one class that knows everything about one kind of plan step.

A primitive (``pick``, ``transport``, a user's ``push``) is a subclass of :class:`Primitive`,
registered by name in :mod:`lgrl.primitives.registry`, the way a ManiSkill task is one class behind
``@register_env``. It holds, for its kind of step:

- planning: the call schema the task planner fills (:attr:`Primitive.call_model`), the pose spec the
  affordance planner fills (:attr:`Primitive.spec_model`), the text and prompt the planners show,
  and its checks against the scene (objects, roles, keypoints, axes);
- execution: the per-env goal of each alternative (:meth:`Primitive.candidates`), a table of phase
  targets (:meth:`Primitive.phase_rows`), its phase transitions and end test
  (:meth:`Primitive.advance`), optional closed-loop goal tracking (:meth:`Primitive.track`);
- learning: its intrinsic reward (:meth:`Primitive.reward`).

Planners, plan validation, the executor and the residual env only loop over the plan's steps and
call these methods; none of them knows a primitive by name.

Every primitive runs on the same four-slot phase machine (:class:`Phase`): a pre-contact pose, a
(possibly guarded) approach, a gripper action, a retreat. What each slot means is the primitive's
choice, given by its phase rows: an offset back along the approach axis, a gripper command and a
speed class.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from enum import EnumType, IntEnum
from typing import TYPE_CHECKING, Any, ClassVar, Generic, Literal, TypeVar

import torch
from pydantic import BaseModel

from lgrl.deprecation import warn_renamed
from lgrl.envs.scene import Role
from lgrl.planning.json_schema import Allowed, model_schema
from lgrl.planning.scene_check import objects_with_roles
from lgrl.planning.schemas import PlanStep, PrimitiveCall
from lgrl.primitives.pd import pose_error

if TYPE_CHECKING:
    from lgrl.envs.scene import ObjectFrames, SceneDescription
    from lgrl.envs.state import TaskState
    from lgrl.planning.templates import PromptTemplate
    from lgrl.residual.rewards import RewardConfig
    from lgrl.robot import RobotDescription

Tensor = torch.Tensor


#: Phase names of lgrl 0.1 -> their names since 0.2 (deprecated aliases until 0.3).
_RENAMED_PHASES = {"GRIP": "CONTACT", "LIFT": "RETREAT"}


class _PhaseType(EnumType):
    """Phase's metaclass: a 0.1 phase name (``Phase.GRIP``, ``Phase["LIFT"]``) still resolves,
    warning once that it is deprecated and what it became."""

    if not TYPE_CHECKING:  # to the type checker, the old names do not exist

        def __getattr__(cls, name):
            new = _RENAMED_PHASES.get(name)
            if new is None:
                return super().__getattr__(name)
            warn_renamed(f"Phase.{name}", f"Phase.{new}")
            return cls[new]

        def __getitem__(cls, name):
            new = _RENAMED_PHASES.get(name)
            if new is not None:
                warn_renamed(f"Phase.{name}", f"Phase.{new}")
                name = new
            return super().__getitem__(name)


class Phase(IntEnum, metaclass=_PhaseType):
    """The four slots of every primitive's state machine (what each does is the primitive's): to
    the pre-pose, the approach to the goal, what happens at the goal (a pick closes the gripper, a
    transport releases, a push pushes) and the retreat along the approach axis."""

    PRE = 0
    APPROACH = 1
    CONTACT = 2
    RETREAT = 3


#: Speed class of a phase: free-space motion, fine guarded approach, or insertion.
Speed = Literal["free", "fine", "insert"]


@dataclass(frozen=True)
class PhaseRow:
    """Target of one phase: ``distance`` (m) back from the goal along the approach direction,
    the gripper command, and the speed class (``fine`` and ``insert`` are guarded approaches:
    slow along the approach axis, full speed across it)."""

    distance: float
    gripper: float
    speed: Speed = "free"
    #: The policy may open the gripper here, once the held object is blocked (``Tolerances.
    #: stall_tolerance``): the residual's gripper weight becomes
    #: ``ResidualConfig.release_authority``, enough to override the closed command, and an
    #: opening the policy commands ends the phase as a release. The plan's goal may be out of
    #: reach (a cube placed "centroid on centroid" cannot get there); LLM-TALE's place hands the
    #: gripper to the policy after contact for the same reason.
    policy_release: bool = False


@dataclass(frozen=True)
class Candidates:
    """Goals of every alternative of one step for B envs that start it.

    ``goals`` (B, m, 7) are EE goal poses, ``approach`` (B, m, 3) unit directions of the final
    approach (from the pre-contact pose towards the goal). ``slots`` are per-env values the
    primitive keeps for the rest of the step: (B, m, d) per alternative or (B, d) for all.
    """

    goals: Tensor
    approach: Tensor
    slots: Mapping[str, Tensor] = dataclasses.field(default_factory=dict)


@dataclass
class StepContext:
    """What one control step of the executor knows, computed once and shared by every step of
    the plan. Boolean and float tensors are (N,) over all envs; a primitive masks with ``here``."""

    state: TaskState
    tcp: Tensor  # (N, 7) TCP pose, on the executor's device
    phase: Tensor  # (N,) long, current phase
    phase_steps: Tensor  # (N,) long, control steps spent in it
    object_position: Tensor  # (N, 3) the current step's object
    object_speed: Tensor  # (N,) m per control step of that object
    opening: Tensor  # (N,) m between the fingers
    #: (N,) the last applied action opened the gripper in a ``policy_release`` phase.
    policy_opened: Tensor
    approach: Tensor  # (N, 3) approach direction of the current step
    goal: Tensor  # (N, 7) EE goal of the current step
    slots: dict[str, Tensor]  # the executor's per-env slots (writable)
    tolerances: Tolerances
    robot: RobotDescription
    #: (N,) m and rad from the TCP to the current phase target, set by the executor after
    #: tracking and before the transitions (:meth:`measure`).
    distance: Tensor = dataclasses.field(init=False)
    angle: Tensor = dataclasses.field(init=False)
    #: The position (N, 3) and rotation-vector (N, 3) errors they were measured from.
    error: tuple[Tensor, Tensor] = dataclasses.field(init=False)
    #: Filled by the primitives: the next phase of each env, and which envs finished their step.
    next_phase: Tensor = dataclasses.field(init=False)
    done: Tensor = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        self.next_phase = self.phase.clone()
        self.done = torch.zeros_like(self.phase, dtype=torch.bool)

    def measure(self, target: Tensor) -> None:
        self.error = pose_error(self.tcp, target)
        self.distance, self.angle = self.error[0].norm(dim=-1), self.error[1].norm(dim=-1)

    def reached(self, position: float, rotation: float) -> Tensor:
        return (self.distance < position) & (self.angle < rotation)

    def holding(self) -> Tensor:
        """(N,) the fingers are closed on something (not on nothing)."""
        return self.opening > self.tolerances.empty_grip_opening

    def static(self) -> Tensor:
        return self.object_speed < self.tolerances.static_tolerance

    def go(self, here: Tensor, source: Phase, condition: Tensor, target: Phase) -> None:
        """Envs of ``here`` in phase ``source`` where ``condition`` holds move to ``target``."""
        self.next_phase[here & (self.phase == source) & condition] = target

    def finish(self, here: Tensor, condition: Tensor) -> None:
        self.done |= here & condition


@dataclass(frozen=True)
class Tolerances:
    """Shared end tests of the phase machine (m, rad, m per control step)."""

    reach_tolerance: float = 0.012
    fine_tolerance: float = 0.006
    rotation_tolerance: float = 0.2
    #: Leaving a pre-contact pose needs only this; the rotation finishes during the approach
    #: (rotating is the slowest motion: pd_ee_delta_pose turns at most ~0.8 rad/s).
    pre_rotation_tolerance: float = 0.4
    #: Object displacement per step below which it counts as static.
    static_tolerance: float = 0.003
    #: A held object counts as blocked (in contact) in a guarded descent once it moves less than
    #: this per control step after ``stall_steps`` steps of the phase: only then may the policy
    #: release it (``PhaseRow.policy_release``). Free, the descent moves it about 3 mm a step.
    stall_tolerance: float = 0.001
    stall_steps: int = 2
    #: Gripper opening (m) below which closed fingers hold nothing.
    empty_grip_opening: float = 0.004


SpecT = TypeVar("SpecT", bound=BaseModel)
StepT = TypeVar("StepT", bound=PlanStep)
ParamsT = TypeVar("ParamsT")


class Primitive(ABC, Generic[StepT, SpecT, ParamsT]):
    """Base class of every primitive; see the module docstring. Subclasses set the class
    attributes and implement the abstract methods; :func:`register_primitive` adds them."""

    #: The name plans use (``"pick"``).
    name: ClassVar[str]
    #: Schema of a task-planner call of this primitive (fields beyond ``name``/``object``).
    call_model: ClassVar[type[PrimitiveCall]]
    #: Schema of a planned step: the call fields plus ``alternatives: list[...]`` of its spec.
    step_model: ClassVar[type[PlanStep]]
    #: Schema of the affordance planner's answer for one alternative.
    spec_model: ClassVar[type[BaseModel]]
    #: Dataclass of this primitive's tunables; a task profile overrides fields by name.
    params_type: ClassVar[type[Any]]
    #: The primitive as the task planner's prompt lists it: signature, meaning, JSON call form.
    planner_text: ClassVar[str]
    #: Name of the affordance planner in messages ("pick affordance planner").
    affordance_title: ClassVar[str]
    #: Per-env values (name -> width) the executor keeps for this primitive's steps.
    slot_widths: ClassVar[dict[str, int]] = {}
    #: Roles of the objects a call may name as its ``object`` (its checks and its schema).
    object_roles: ClassVar[tuple[Role, ...]] = tuple(Role)

    # ------------------------------------------------------------------ answer schemas
    def call_enums(self, scene: SceneDescription) -> dict[str, Allowed]:
        """Names each field of a call may take in ``scene`` (the schema the task planner gets);
        a primitive with more named fields adds them."""
        return {"object": objects_with_roles(scene, self.object_roles)}

    def spec_enums(self, scene: SceneDescription, call: StepT) -> dict[str, Allowed]:
        """Names each field of ``call``'s spec may take (the affordance planner's schema)."""
        return {}

    def call_schema(self, scene: SceneDescription) -> dict[str, Any]:
        return model_schema(self.call_model, self.call_enums(scene))

    def spec_schema(self, scene: SceneDescription, call: StepT) -> dict[str, Any]:
        return model_schema(self.spec_model, self.spec_enums(scene, call))

    # ------------------------------------------------------------------ planning
    @abstractmethod
    def affordance_prompt(self) -> PromptTemplate:
        """The prompt of this primitive's affordance planner (placeholders: scene, instruction,
        plan, primitive, alternative)."""

    def call_problems(
        self, scene: SceneDescription, call: StepT, held: str | None, where: str
    ) -> tuple[list[str], str | None]:
        """Problems of ``call`` given the object held before it; and the object held after it.

        Default: the gripper must be empty and the call holds nothing afterwards.
        """
        problems = (
            [] if held is None else [f"{where}: the gripper still holds {held}; place it first"]
        )
        return problems, None

    @abstractmethod
    def spec_problems(self, scene: SceneDescription, call: StepT, spec: SpecT) -> list[str]:
        """What in ``spec`` does not fit ``scene`` (empty = valid), phrased for the LLM."""

    @abstractmethod
    def describe_spec(self, spec: SpecT) -> str:
        """One line for people, e.g. ``grasp at Peg.end, gripper z: ABSOLUTE_VERTICAL``."""

    # ------------------------------------------------------------------ execution
    def make_params(self, overrides: Mapping[str, Any]) -> ParamsT:
        """The tunables with a profile's overrides; unknown names are an error."""
        known = {f.name for f in dataclasses.fields(self.params_type)}
        if unknown := set(overrides) - known:
            raise ValueError(
                f"primitive {self.name!r} has no parameters {sorted(unknown)}; "
                f"its parameters are {sorted(known)}"
            )
        params: ParamsT = self.params_type(**overrides)
        return params

    @abstractmethod
    def phase_rows(
        self, step: StepT, params: ParamsT, robot: RobotDescription
    ) -> dict[Phase, PhaseRow]:
        """Target offset, gripper command and speed class of each phase of ``step``."""

    @abstractmethod
    def candidates(
        self, step: StepT, frames: ObjectFrames, state: TaskState, tcp: Tensor, params: ParamsT
    ) -> Candidates:
        """Goals of every alternative of ``step`` for the B envs of ``state`` that start it."""

    @abstractmethod
    def advance(self, step: StepT, ctx: StepContext, here: Tensor, params: ParamsT) -> None:
        """Phase transitions and the end test of ``step`` for the envs of ``here``
        (via :meth:`StepContext.go` and :meth:`StepContext.finish`)."""

    def track(self, step: StepT, ctx: StepContext, here: Tensor, params: ParamsT) -> None:
        """Optionally re-aim the EE goal of the envs of ``here`` while the step runs, by writing
        rows of ``ctx.goal``. Called every control step before :meth:`advance`; default: no-op."""

    def scoring_gripper(self, step: StepT, params: ParamsT, robot: RobotDescription) -> float:
        """Gripper goal the critic sees when it scores this step's alternatives."""
        return self.phase_rows(step, params, robot)[Phase.PRE].gripper

    # ------------------------------------------------------------------ learning
    @abstractmethod
    def reward(
        self,
        step: StepT,
        state: TaskState,
        goal: Tensor,
        slots: Mapping[str, Tensor],
        config: RewardConfig,
    ) -> Tensor:
        """Intrinsic reward (N,) of ``step`` for every env of ``state`` (the executor keeps the
        rows of the envs that run it: computing all rows is cheaper than selecting them)."""
