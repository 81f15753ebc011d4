"""TakeLidOffSaucepan-v1: RLBench's "take lid off saucepan" rebuilt in ManiSkill3 from primitives.

Everything is built from boxes and cylinders in code (no asset downloads). The saucepan is a
kinematic body (pot + side handle); the lid is a dynamic disc with a cylindrical knob on top.

The file is a complete lgrl task, written only against lgrl's public interface, the way a user's
task file is (see ``docs/adding-a-task.md``): the ManiSkill env class, its adapter and its plan.
lgrl finds it through the ``lgrl.tasks`` entry point in ``pyproject.toml``.
"""

from __future__ import annotations

import math
from typing import Any

import sapien
import sapien.physx
import sapien.render
import torch
from mani_skill.utils.geometry.rotation_conversions import quaternion_apply
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.actor import Actor
from mani_skill.utils.structs.pose import Pose

from lgrl.envs import register_adapter
from lgrl.envs.adapters import TaskAdapter
from lgrl.envs.profile import TaskProfile
from lgrl.envs.scene import Role
from lgrl.envs.state import TaskState
from lgrl.envs.task_object import X_AXIS, Z_AXIS, Part, TaskObject, local_point
from lgrl.geometry import yaw_to_quat
from lgrl.planning.schemas import LGRL_REFERENCE_PROVENANCE
from lgrl.tasks.base import TableTopTask

# SAPIEN cylinders lie along their local x-axis; this rotation (90 deg about y) stands them up.
_X_TO_Z = sapien.Pose(q=[math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])


TASK_ID = "TakeLidOffSaucepan-v1"
#: The one statement of the task, for the planners and the plan below.
INSTRUCTION = "Take the lid off the saucepan."
#: ManiSkill's episode length for the env (lgrl's own is the profile's).
EPISODE_STEPS = 50


@register_env(TASK_ID, max_episode_steps=EPISODE_STEPS)
class TakeLidOffSaucepanEnv(TableTopTask):
    """**Task Description:**
    Take the lid off a saucepan: grasp the knob on top of the lid with the Panda robot and lift the
    lid off the pan's rim. The saucepan (a pot with a side handle) is fixed to the table; the lid is
    a free, dynamic disc with a cylindrical knob, resting on the pot's rim.

    Frames: the saucepan's origin is the centre of the pot's base, on the table (z = 0), with its
    local +x-axis pointing along the handle. The lid's origin is the centre of the disc (mid
    thickness); its knob's centre sits ``knob_offset`` = (0, 0, lid_thickness / 2 + knob_height / 2)
    from it in the lid frame, and the knob's top at ``lid_thickness / 2 + knob_height``. A lid
    resting on the rim has its origin at height ``lid_rest_height`` = pan_height + lid_thickness / 2.

    **Randomizations:**
    - the saucepan's xy position is sampled uniformly in [-0.1, 0.1] x [-0.1, 0.1] around
      ``pan_spawn_center`` (in front of the robot, within reach)
    - the saucepan's yaw (the handle's direction) is sampled uniformly in [-pi, pi)
    - the lid is centred on the rim, with its yaw sampled uniformly in
      [-``lid_yaw_noise``, ``lid_yaw_noise``]

    **Success Conditions:**
    - the lid is at least ``lift_height`` (0.05 m) above its resting height on the rim, and
    - the robot is grasping the lid (``agent.is_grasping(lid)``)
    """

    # Saucepan (pot + handle), all in metres.
    pan_radius: float = 0.09
    pan_height: float = 0.08  # rim height above the table
    handle_length: float = 0.10  # radial extent of the handle beyond the pot's wall
    handle_half_width: float = 0.012
    handle_half_thickness: float = 0.008
    handle_height: float = 0.065  # handle centre height above the table
    # Lid (disc + knob).
    lid_radius: float = 0.095
    lid_thickness: float = 0.01
    knob_height: float = 0.03
    knob_half_width: float = 0.01  # knob radius (the knob is 2 cm wide)
    # Derived (recomputed in __init__ so subclasses may override the sizes above):
    knob_offset_z: float = lid_thickness / 2 + knob_height / 2  # knob centre above the lid origin
    knob_offset: tuple[float, float, float] = (0.0, 0.0, knob_offset_z)  # in the lid frame
    knob_top_z: float = lid_thickness / 2 + knob_height  # knob top above the lid origin
    lid_rest_height: float = pan_height + lid_thickness / 2  # lid origin's z resting on the rim
    lid_density: float = 600.0  # kg/m^3: the disc weighs ~0.17 kg
    lid_friction: float = 1.0
    # Task.
    lift_height: float = 0.05  # success threshold on the lid's rise above its resting height
    pan_spawn_center: tuple[float, float] = (0.0, 0.0)
    pan_spawn_half_size: float = 0.1
    lid_yaw_noise: float = math.pi / 12
    # Cameras (world frame, m) and the dense reward's largest value (see TableTopTask).
    base_camera_eye = (0.3, 0.0, 0.6)
    base_camera_target = (-0.1, 0.0, 0.1)
    render_camera_eye = (0.6, 0.7, 0.6)
    render_camera_target = (0.0, 0.0, 0.2)
    max_dense_reward = 5.0

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.knob_offset_z = self.lid_thickness / 2 + self.knob_height / 2
        self.knob_offset = (0.0, 0.0, self.knob_offset_z)
        self.knob_top_z = self.lid_thickness / 2 + self.knob_height
        self.lid_rest_height = self.pan_height + self.lid_thickness / 2
        super().__init__(*args, **kwargs)

    def _load_scene(self, options: dict[str, Any]) -> None:
        super()._load_scene(options)
        self.saucepan = self._build_saucepan()
        self.lid = self._build_lid()

    def _build_saucepan(self) -> Actor:
        builder = self.scene.create_actor_builder()
        steel = sapien.render.RenderMaterial(base_color=[0.6, 0.6, 0.65, 1.0], metallic=0.8)
        black = sapien.render.RenderMaterial(base_color=[0.1, 0.1, 0.1, 1.0])
        pan_material = sapien.physx.PhysxMaterial(
            static_friction=0.6, dynamic_friction=0.6, restitution=0.0
        )
        body_pose = sapien.Pose(p=[0.0, 0.0, self.pan_height / 2]) * _X_TO_Z
        half_len = self.pan_height / 2
        builder.add_cylinder_collision(
            pose=body_pose, radius=self.pan_radius, half_length=half_len, material=pan_material
        )
        builder.add_cylinder_visual(
            pose=body_pose, radius=self.pan_radius, half_length=half_len, material=steel
        )
        # The handle overlaps the wall by 5 mm so the two read as one piece.
        handle_half = [
            self.handle_length / 2 + 0.0025,
            self.handle_half_width,
            self.handle_half_thickness,
        ]
        handle_x = self.pan_radius - 0.005 + handle_half[0]
        handle_pose = sapien.Pose(p=[handle_x, 0.0, self.handle_height])
        builder.add_box_collision(pose=handle_pose, half_size=handle_half)
        builder.add_box_visual(pose=handle_pose, half_size=handle_half, material=black)
        builder.set_initial_pose(sapien.Pose(p=[0.0, 0.0, 0.0]))
        return builder.build_kinematic(name="saucepan")

    def _build_lid(self) -> Actor:
        builder = self.scene.create_actor_builder()
        glass = sapien.render.RenderMaterial(base_color=[0.75, 0.85, 0.9, 1.0])
        red = sapien.render.RenderMaterial(base_color=[0.8, 0.1, 0.1, 1.0])
        lid_material = sapien.physx.PhysxMaterial(
            static_friction=self.lid_friction, dynamic_friction=self.lid_friction, restitution=0.0
        )
        disc_half = self.lid_thickness / 2
        builder.add_cylinder_collision(
            pose=_X_TO_Z,
            radius=self.lid_radius,
            half_length=disc_half,
            material=lid_material,
            density=self.lid_density,
        )
        builder.add_cylinder_visual(
            pose=_X_TO_Z, radius=self.lid_radius, half_length=disc_half, material=glass
        )
        knob_pose = sapien.Pose(p=list(self.knob_offset)) * _X_TO_Z
        builder.add_cylinder_collision(
            pose=knob_pose,
            radius=self.knob_half_width,
            half_length=self.knob_height / 2,
            material=lid_material,
            density=self.lid_density,
        )
        builder.add_cylinder_visual(
            pose=knob_pose,
            radius=self.knob_half_width,
            half_length=self.knob_height / 2,
            material=red,
        )
        builder.set_initial_pose(sapien.Pose(p=[0.0, 0.0, self.lid_rest_height]))
        return builder.build(name="lid")

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict[str, Any]) -> None:
        super()._initialize_episode(env_idx, options)
        with torch.device(self.device):
            b = len(env_idx)
            xyz = torch.zeros((b, 3))
            xyz[:, :2] = (torch.rand((b, 2)) * 2 - 1) * self.pan_spawn_half_size
            xyz[:, 0] += self.pan_spawn_center[0]
            xyz[:, 1] += self.pan_spawn_center[1]
            pan_yaw = (torch.rand(b) * 2 - 1) * math.pi
            self.saucepan.set_pose(Pose.create_from_pq(p=xyz, q=yaw_to_quat(pan_yaw)))

            lid_xyz = xyz.clone()
            lid_xyz[:, 2] = self.lid_rest_height
            lid_yaw = (torch.rand(b) * 2 - 1) * self.lid_yaw_noise
            self.lid.set_pose(Pose.create_from_pq(p=lid_xyz, q=yaw_to_quat(lid_yaw)))
            self.lid.set_linear_velocity(torch.zeros((b, 3)))
            self.lid.set_angular_velocity(torch.zeros((b, 3)))

    @property
    def knob_pos(self) -> torch.Tensor:
        """(N, 3) world position of the knob's centre."""
        offset = torch.tensor(self.knob_offset, device=self.device, dtype=torch.float32)
        lid_pose = self.lid.pose
        rotated: torch.Tensor = quaternion_apply(lid_pose.q, offset.expand(lid_pose.p.shape[0], 3))
        centre: torch.Tensor = lid_pose.p
        return centre + rotated

    def evaluate(self) -> dict[str, torch.Tensor]:
        lid_lift = self.lid.pose.p[:, 2] - self.lid_rest_height
        is_lid_lifted = lid_lift >= self.lift_height
        is_lid_grasped = self.agent.is_grasping(self.lid)
        return {
            "success": is_lid_lifted & is_lid_grasped,
            "is_lid_lifted": is_lid_lifted,
            "is_lid_grasped": is_lid_grasped,
            "lid_lift": lid_lift,
        }

    def _get_obs_task_state(self, info: dict[str, Any]) -> dict[str, torch.Tensor]:
        knob_pos = self.knob_pos
        return dict(
            lid_pose=self.lid.pose.raw_pose,
            knob_pos=knob_pos,
            tcp_to_knob_pos=knob_pos - self.agent.tcp.pose.p,
        )

    def compute_dense_reward(
        self, obs: Any, action: torch.Tensor, info: dict[str, Any]
    ) -> torch.Tensor:
        tcp_to_knob = torch.linalg.norm(self.knob_pos - self.agent.tcp.pose.p, axis=1)
        reward: torch.Tensor = 1 - torch.tanh(5 * tcp_to_knob)
        is_grasped = info["is_lid_grasped"].float()
        reward = reward + is_grasped
        lift_fraction = torch.clamp(info["lid_lift"] / self.lift_height, 0.0, 1.0)
        reward = reward + 2 * lift_fraction * is_grasped
        reward[info["success"]] = self.max_dense_reward
        return reward


#: The saucepan's "above" keypoint: this far above the centre of its rim (m).
_ABOVE_RIM = 0.12


def _rim(state: TaskState) -> torch.Tensor:
    return local_point(z=state["pan_height"])


def _above_rim(state: TaskState) -> torch.Tensor:
    return local_point(z=state["pan_height"] + _ABOVE_RIM)


LID = TaskObject(
    "Lid",
    "a flat round lid resting on the saucepan's rim, with a small cylindrical knob on top",
    Role.GRASPABLE,
    keypoints={
        "centroid": Part("centre of the lid's disc"),
        "knob": Part(
            "centre of the knob on top of the lid", lambda s: local_point(z=s["knob_offset_z"])
        ),
    },
    axes={
        "z_axis": Part("the lid's normal, pointing up while it rests on the pan", Z_AXIS),
        "x_axis": Part("a horizontal axis in the lid's plane", X_AXIS),
    },
    actor="lid",
)
SAUCEPAN = TaskObject(
    "Saucepan",
    "a saucepan fixed on the table, with a side handle; the lid covers its opening",
    Role.FIXED,
    keypoints={
        "centroid": Part("centre of the pot's base on the table"),
        "rim": Part("centre of the pot's opening, at the rim", _rim),
        "above": Part("a point 12 cm above the centre of the rim, clear of the pot", _above_rim),
    },
    axes={
        "z_axis": Part("the pot's vertical axis, pointing up", Z_AXIS),
        "handle_axis": Part("horizontal, from the pot's centre towards its handle", X_AXIS),
    },
    actor="saucepan",
)


@register_adapter
class TakeLidOffSaucepanAdapter(TaskAdapter):
    """Lid (graspable, by its knob) and Saucepan (fixed); the plan lifts the lid above the pan."""

    task_id = TASK_ID
    maniskill_id = TASK_ID
    instruction = INSTRUCTION
    default_episode_steps = EPISODE_STEPS
    objects = (LID, SAUCEPAN)
    grasp_info_keys = {"Lid": "is_lid_grasped"}

    def profile(self) -> TaskProfile:
        return TaskProfile(episode_steps=EPISODE_STEPS)  # lgrl keeps ManiSkill's length here

    def extra_fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        return (("knob_offset_z", (1,)), ("pan_height", (1,)))

    def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
        n = env.num_envs
        return {
            "knob_offset_z": torch.full((n, 1), float(env.knob_offset_z), device=env.device),
            "pan_height": torch.full((n, 1), float(env.pan_height), device=env.device),
        }

    def plan_data(self) -> dict[str, Any]:
        return PLAN


#: The shipped plan: authored by the lgrl developers from the scene above, not LLM output.
PLAN: dict[str, Any] = {
    "format": 1,
    "task": TASK_ID,
    "instruction": INSTRUCTION,
    "provenance": dict(LGRL_REFERENCE_PROVENANCE),
    "primitives": [
        {
            "name": "pick",
            "object": "Lid",
            "alternatives": [
                {
                    "description": "grasp the lid by its knob from above",
                    "spec": {
                        "position": "Lid.knob",
                        "z_axis": "ABSOLUTE_VERTICAL",
                        "x_axis": "DEFAULT",
                    },
                }
            ],
        },
        {
            "name": "transport",
            "object": "Lid",
            "target": "Saucepan",
            "mode": "DEFAULT",
            "alternatives": [
                {
                    "description": "lift the lid straight up, clear of the saucepan",
                    "spec": {
                        "object_keypoint": "Lid.centroid",
                        "target_keypoint": "Saucepan.above",
                        "aligned_axes": [],
                        "approach_axis": "ABSOLUTE_VERTICAL",
                        "offset": 0.0,
                    },
                }
            ],
        },
    ],
}
