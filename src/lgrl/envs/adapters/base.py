"""Task adapters: the one place that knows a ManiSkill task's internals.

An adapter declares the task's objects once (:class:`~lgrl.envs.task_object.TaskObject`: role,
description, keypoints and axes with their words and local offsets), from which both what planners
read (instruction + :class:`SceneDescription`) and the batched object frames are derived; it reads
the privileged state from the unwrapped ManiSkill env (batched, so one code path serves 1 CPU env
and thousands of GPU envs), and gives the task's :class:`TaskProfile` (what is tuned per task) and
its shipped plan.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from collections.abc import Mapping
from functools import cached_property
from importlib.resources import files
from typing import TYPE_CHECKING, Any, ClassVar

import torch

from lgrl.control.ik import ik_failed
from lgrl.deprecation import warn_renamed
from lgrl.envs.profile import TaskProfile
from lgrl.envs.scene import ObjectFrame, ObjectFrames, SceneDescription
from lgrl.envs.state import StateLayout, TaskState
from lgrl.envs.task_object import TaskObject, Vector, object_frame
from lgrl.errors import TaskDefinitionError
from lgrl.registration import where
from lgrl.robot import PANDA, RobotDescription

if TYPE_CHECKING:  # gymnasium loads when an env is made
    import gymnasium as gym


class TaskAdapter(ABC):
    """Base class; subclasses set the class attributes (``objects`` among them) and implement the
    abstract methods."""

    task_id: ClassVar[str]
    maniskill_id: ClassVar[str]
    instruction: ClassVar[str]
    #: ManiSkill's own episode length (the task profile's is the one lgrl trains with).
    default_episode_steps: ClassVar[int]
    #: The robot (joints, TCP, gripper values, action layout).
    robot: ClassVar[RobotDescription] = PANDA
    #: Every object a plan may name, declared once (its words and its geometry together).
    objects: ClassVar[tuple[TaskObject, ...]]
    #: Sentences planners read after the objects (what the scene's words alone do not say).
    scene_notes: ClassVar[tuple[str, ...]] = ()
    #: Graspable objects (by scene role) -> key of ManiSkill's evaluate() info that already holds
    #: their grasp flag; the others are computed with ``agent.is_grasping``. Reusing the flag
    #: halves the cost of reading the state.
    grasp_info_keys: ClassVar[dict[str, str]] = {}
    #: Fields of :meth:`extra_fields` -> key of evaluate()'s info that already holds them (a
    #: contact force, a tilt): read from the step's info, so :meth:`read_extra` leaves them out
    #: and nothing is computed twice per step.
    extra_info_keys: ClassVar[dict[str, str]] = {}
    #: Extra make() kwargs that the task needs for speed or determinism.
    make_kwargs: ClassVar[dict[str, Any]] = {}
    #: CPU workers re-draw a task's random scene (object sizes) every this many resets (0: never
    #: after the first). A seeded reset always re-draws, so a seed fixes what follows. GPU envs
    #: never re-draw: ManiSkill cannot reconfigure during the partial resets they rely on, and
    #: their many parallel envs already each draw their own scene.
    cpu_reconfiguration_freq: ClassVar[int] = 0

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        # lgrl 0.1's adapters named their bodies in an ``object_attributes`` dict and wrote
        # scene() and frames() themselves; such an adapter still works (deprecated until 0.3).
        if isinstance(cls.__dict__.get("object_attributes"), dict):
            warn_renamed(
                "TaskAdapter.object_attributes (a dict)",
                "objects = (TaskObject(..., actor=...), ...) (lgrl.envs.task_object)",
                stacklevel=4,  # the class statement (past ABCMeta.__new__)
            )

    def make_env(self, **kwargs: Any) -> gym.Env[Any, Any]:
        """``gym.make`` of this task's ManiSkill env (the caller's kwargs: envs, backend, modes).
        A ``maniskill_id`` that names no registered env is one line naming the adapter to fix,
        not gymnasium's traceback."""
        import gymnasium

        try:
            env = gymnasium.make(self.maniskill_id, **kwargs)
        except gymnasium.error.Error as err:  # NameNotFound, VersionNotFound, ...
            raise TaskDefinitionError(
                f"task {self.task_id}: its maniskill_id {self.maniskill_id!r} is no registered "
                f"ManiSkill env ({err}); fix it in {where(type(self))}"
            ) from None
        # Checked once here: the state is read every step, where a wrong name would be a
        # traceback from deep inside the loop.
        missing = [a for a in self.object_attributes.values() if not hasattr(env.unwrapped, a)]
        if missing:
            env.close()  # type: ignore[no-untyped-call]  # gymnasium leaves close() unannotated
            raise TaskDefinitionError(
                f"task {self.task_id}: {self.maniskill_id} has no attribute {missing[0]!r} (an "
                f"object's actor); fix it in {where(type(self))}"
            )
        return env

    def scene(self) -> SceneDescription:
        """Objects with their roles, keypoints and axes the planners may reference."""
        objects = tuple(o.scene_object() for o in self.objects)
        return SceneDescription(self.task_id, self.instruction, objects, self.scene_notes)

    @cached_property
    def object_attributes(self) -> dict[str, str]:
        """Objects with a body -> the ManiSkill env's attribute holding it (its pose is read into
        the task state every step)."""
        return {o.name: o.actor for o in self.objects if o.actor is not None}

    @abstractmethod
    def profile(self) -> TaskProfile:
        """What is tuned for this task (episode length, λ, distances, gates) over the defaults."""

    def plan_data(self) -> dict[str, Any]:
        """The shipped plan as parsed JSON (validated by :func:`lgrl.planning.store.load_plan`).

        Default: ``lgrl/planning/plans/<task_id>.json``, where the built-in ManiSkill tasks keep
        theirs; a task defined in its own file returns the dict it holds. Raises
        FileNotFoundError when there is none.
        """
        path = files("lgrl.planning").joinpath("plans", f"{self.task_id}.json")
        data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
        return data

    def external_reward(self, state: TaskState) -> torch.Tensor:
        """(N,) reward the task adds on top of LGRL's intrinsic rewards, e.g. penalties for
        collisions or for breaking a constraint the planner is not told about (the residual learns
        them from this reward; the plan cannot).

        Computed from the task state (add what it needs with :meth:`extra_fields`); default 0.
        """
        return torch.zeros(state.num_envs, device=state.tcp_pose.device)

    @cached_property
    def graspable(self) -> tuple[str, ...]:
        """Objects the gripper may close on (from the scene's roles): the state has their flag."""
        return tuple(self.scene().graspable_names())

    @abstractmethod
    def extra_fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """Task-specific state entries (sizes, goal positions) beyond poses and grasp flags."""

    @abstractmethod
    def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
        """Read :meth:`extra_fields` from the unwrapped ManiSkill env, each (N, *shape), but
        those of :attr:`extra_info_keys` (the step's info has them)."""

    def frames(self, state: TaskState) -> ObjectFrames:
        """Batched object frames with local keypoints and axes, from a state."""
        return {o.name: o.frame(state) for o in self.objects}

    def object_frame(
        self,
        pose: torch.Tensor,
        keypoints: Mapping[str, torch.Tensor | Vector],
        axes: Mapping[str, torch.Tensor | Vector],
    ) -> ObjectFrame:
        """Deprecated (lgrl 0.1's frame builder): use :func:`lgrl.envs.task_object.object_frame`,
        or declare the objects with :class:`TaskObject`, whose frames the adapter derives."""
        warn_renamed(
            "TaskAdapter.object_frame",
            "lgrl.envs.task_object.object_frame, or objects = (TaskObject(...), ...)",
        )
        return object_frame(pose, keypoints, axes)

    def layout(self) -> StateLayout:
        fields: list[tuple[str, tuple[int, ...]]] = [
            ("tcp_pose", (7,)),
            ("gripper_opening", (1,)),
            ("arm_qvel", (self.robot.arm_joints,)),
            ("success", (1,)),
            ("ik_failed", (1,)),
        ]
        fields += [(f"pose/{name}", (7,)) for name in self.object_attributes]
        fields += [(f"grasped/{name}", (1,)) for name in self.graspable]
        return StateLayout(tuple(fields) + self.extra_fields())

    def read_state(self, env: Any, info: dict[str, Any] | None = None) -> TaskState:
        """Batched task state of the unwrapped ManiSkill env ``env``.

        ``info`` is the step's info dict when available: its ``success`` saves a second
        ``evaluate()`` call.
        """
        info = info if info and "success" in info else env.evaluate()
        qpos = env.agent.robot.get_qpos()
        n = qpos.shape[0]
        robot = self.robot

        def column(x: Any) -> torch.Tensor:
            # CPUGymWrapper un-batches info, so flags may arrive as numpy scalars.
            return torch.as_tensor(x, device=qpos.device).reshape(n, -1).to(torch.float32)

        values: dict[str, torch.Tensor] = {
            "tcp_pose": env.agent.tcp.pose.raw_pose.to(torch.float32),
            "gripper_opening": column(qpos[:, -robot.finger_joints :].sum(-1)),
            "arm_qvel": column(env.agent.robot.get_qvel()[:, : robot.arm_joints]),
            "success": column(info["success"]),
            "ik_failed": column(ik_failed(env)),
        }
        for name, attr in self.object_attributes.items():
            values[f"pose/{name}"] = getattr(env, attr).pose.raw_pose.to(torch.float32)
        for name in self.graspable:
            key = self.grasp_info_keys.get(name)
            flag = info.get(key) if key else None
            if flag is None:
                flag = env.agent.is_grasping(getattr(env, self.object_attributes[name]))
            values[f"grasped/{name}"] = column(flag)
        extra = self.read_extra(env)
        extra.update({name: info[key] for name, key in self.extra_info_keys.items()})
        values.update({k: column(v) for k, v in extra.items()})
        return TaskState(values)
