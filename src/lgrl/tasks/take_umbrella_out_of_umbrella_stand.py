"""TakeUmbrellaOutOfUmbrellaStand-v1: RLBench's "take umbrella out of umbrella stand", from code.

Everything is built from boxes and cylinders in code (no asset downloads). The stand is a
kinematic square tube (a floor plate and four walls, open at the top); the umbrella is one dynamic
composite actor standing upright in it: a thin shaft, the folded canopy around its lower part (a
cylinder whose flat foot makes the umbrella stand on its own), and a cylindrical handle at the top
that a Panda gripper can take from above or from the side.

The file is a complete lgrl task, written only against lgrl's public interface, the way a user's
task file is (see ``docs/adding-a-task.md``): the ManiSkill env class, its adapter and its plan.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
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
from lgrl.envs.profile import TaskProfile, profile_with
from lgrl.envs.scene import Role
from lgrl.envs.state import TaskState
from lgrl.envs.task_object import X_AXIS, Y_AXIS, Z_AXIS, Part, TaskObject, local_point
from lgrl.geometry import normalize, quat_apply, quat_conjugate, yaw_to_quat
from lgrl.planning.schemas import LGRL_REFERENCE_PROVENANCE
from lgrl.tasks.base import TableTopTask

# SAPIEN cylinders lie along their local x-axis; this rotation (90 deg about y) stands them up.
_X_TO_Z = sapien.Pose(q=[math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])
#: The Stand's ``above`` keypoint, over its opening (local frame).
_ABOVE_OPENING = 0.06
#: Tilt of the Stand's ``side_approach`` below the horizontal. Pointing down a little makes its
#: sign unambiguous (a pick keeps the sign of a named z-axis closest to the TCP's current z, which
#: points down at the start: a level axis would be flipped by noise) and 25 degrees keep the
#: Panda's wrist pitch joint within its limit for a handle this close to the robot (at 15 degrees
#: it hits the limit over most of the spawn range).
_SIDE_TILT_DEG = 25.0
_SIDE_TILT = math.radians(_SIDE_TILT_DEG)


TASK_ID = "TakeUmbrellaOutOfUmbrellaStand-v1"
#: The one statement of the task, for the planners and the plan below.
INSTRUCTION = "Take the umbrella out of the umbrella stand."
#: ManiSkill's episode length for the env (lgrl's own is the profile's).
EPISODE_STEPS = 60


@register_env(TASK_ID, max_episode_steps=EPISODE_STEPS)
class TakeUmbrellaOutOfUmbrellaStandEnv(TableTopTask):
    """**Task Description:**
    Take the umbrella out of the umbrella stand: grasp the umbrella's handle with the Panda robot
    (from above or from the side, both work) and lift the umbrella until it is completely out of
    the stand, holding it above the stand. The stand is a square tube fixed on the table, open at
    the top; the umbrella is a free, dynamic body standing upright inside it on its flat foot (the
    folded canopy, 5 mm clear of the walls), so it can lean only a few degrees.

    Frames: the stand's origin is the centre of its base on the table (z = 0), its local z-axis
    points up; its opening (the centre of the top of the tube) is at ``stand_height``. The
    umbrella's origin is the centre of its bottom (the tip of the shaft), its local z-axis runs
    along the shaft towards the handle; the handle spans ``handle_bottom_z`` to ``length`` along it.
    Standing in the stand, the umbrella's bottom rests on the stand's floor at ``floor_thickness``.

    **Randomizations:**
    - the robot's joints start at ``robot_start_qpos`` (the arm raised, its TCP ~0.40 m above the
      table) plus Gaussian noise of std ``robot_init_qpos_noise`` (0.02 rad)
    - the stand's xy position is sampled uniformly in [-0.04, 0.04] x [-0.08, 0.08] around
      ``stand_spawn_center`` = (0.06, 0.0), in front of the robot: within this range the Panda
      both lifts the umbrella from above (farther, the raised arm runs out of reach) and takes it
      from the side (nearer, the wrist's pitch joint runs into its limit)
    - the stand's yaw is sampled uniformly in [-pi/4, pi/4) (a square tube: all yaws alike)
    - the umbrella stands upright on the stand's floor, its xy offset from the tube's axis sampled
      uniformly in [-``umbrella_xy_noise``, ``umbrella_xy_noise``]^2 and its yaw in [-pi, pi)

    **Success Conditions:**
    - the umbrella's bottom is at least ``clear_margin`` (0.03 m) above the top of the stand
      (``stand_height`` = 0.10 m), and
    - the robot is grasping the umbrella (``agent.is_grasping(umbrella)``)
    """

    # Stand (square tube), metres.
    stand_height: float = 0.10  # top of the walls above the table
    stand_inner_half: float = 0.026  # half the inner width of the tube
    wall_thickness: float = 0.008
    floor_thickness: float = 0.01
    # Umbrella, metres, along its local z from its bottom.
    length: float = 0.26  # bottom to the top of the handle
    shaft_radius: float = 0.006
    canopy_radius: float = 0.018  # the folded canopy (and the foot the umbrella stands on)
    canopy_top_z: float = 0.14
    handle_radius: float = 0.015
    handle_bottom_z: float = 0.20
    umbrella_density: float = 400.0  # kg/m^3: the umbrella weighs ~0.08 kg
    umbrella_friction: float = 1.0
    # Task.
    clear_margin: float = 0.03  # success: the bottom this far above the stand's top
    stand_spawn_center: tuple[float, float] = (0.06, 0.0)
    stand_spawn_half_size: tuple[float, float] = (0.04, 0.08)
    # Robot: the arm starts raised (TCP ~0.40 m above the table, pointing down, above the table's
    # centre, as RLBench's Panda does): from ManiSkill's usual start (TCP at 0.18 m) every
    # straight path to the handle (top at 0.27 m) would sweep the hand through the umbrella.
    robot_start_qpos: tuple[float, ...] = (
        0.0,
        0.15,
        0.0,
        -1.70,
        0.0,
        1.85,
        math.pi / 4,
        0.04,
        0.04,
    )
    umbrella_xy_noise: float = 0.003
    # Cameras (world frame, m) and the dense reward's largest value (see TableTopTask).
    base_camera_eye = (0.3, 0.0, 0.6)
    base_camera_target = (-0.1, 0.0, 0.1)
    render_camera_eye = (0.6, 0.7, 0.6)
    render_camera_target = (0.0, 0.0, 0.2)
    max_dense_reward = 5.0

    @property
    def handle_center_z(self) -> float:
        """Height of the handle's centre along the umbrella's axis, from its bottom."""
        return (self.handle_bottom_z + self.length) / 2

    def _load_scene(self, options: dict[str, Any]) -> None:
        super()._load_scene(options)
        self.stand = self._build_stand()
        self.umbrella = self._build_umbrella()

    def _build_stand(self) -> Actor:
        builder = self.scene.create_actor_builder()
        color = sapien.render.RenderMaterial(base_color=[0.25, 0.3, 0.35, 1.0], metallic=0.5)
        material = sapien.physx.PhysxMaterial(
            static_friction=0.3, dynamic_friction=0.3, restitution=0.0
        )
        outer = self.stand_inner_half + self.wall_thickness
        parts: list[tuple[list[float], list[float]]] = [
            ([0.0, 0.0, self.floor_thickness / 2], [outer, outer, self.floor_thickness / 2])
        ]
        wall_half_z = (self.stand_height - self.floor_thickness) / 2
        wall_z = self.floor_thickness + wall_half_z
        offset = self.stand_inner_half + self.wall_thickness / 2
        # Two walls span the full outer width along x, the other two fit between them.
        parts.append(([offset, 0.0, wall_z], [self.wall_thickness / 2, outer, wall_half_z]))
        parts.append(([-offset, 0.0, wall_z], [self.wall_thickness / 2, outer, wall_half_z]))
        inner = self.stand_inner_half
        parts.append(([0.0, offset, wall_z], [inner, self.wall_thickness / 2, wall_half_z]))
        parts.append(([0.0, -offset, wall_z], [inner, self.wall_thickness / 2, wall_half_z]))
        for p, half in parts:
            pose = sapien.Pose(p=p)
            builder.add_box_collision(pose=pose, half_size=half, material=material)
            builder.add_box_visual(pose=pose, half_size=half, material=color)
        builder.set_initial_pose(sapien.Pose(p=[0.0, 0.0, 0.0]))
        return builder.build_kinematic(name="umbrella_stand")

    def _build_umbrella(self) -> Actor:
        builder = self.scene.create_actor_builder()
        material = sapien.physx.PhysxMaterial(
            static_friction=self.umbrella_friction,
            dynamic_friction=self.umbrella_friction,
            restitution=0.0,
        )
        fabric = sapien.render.RenderMaterial(base_color=[0.1, 0.2, 0.6, 1.0])
        metal = sapien.render.RenderMaterial(base_color=[0.7, 0.7, 0.7, 1.0], metallic=0.8)
        wood = sapien.render.RenderMaterial(base_color=[0.45, 0.25, 0.1, 1.0])
        # (bottom z, top z, radius, colour) of each coaxial cylinder.
        parts = [
            (0.0, self.canopy_top_z, self.canopy_radius, fabric),
            (self.canopy_top_z, self.handle_bottom_z, self.shaft_radius, metal),
            (self.handle_bottom_z, self.length, self.handle_radius, wood),
        ]
        for bottom, top, radius, colour in parts:
            pose = sapien.Pose(p=[0.0, 0.0, (bottom + top) / 2]) * _X_TO_Z
            half = (top - bottom) / 2
            builder.add_cylinder_collision(
                pose=pose,
                radius=radius,
                half_length=half,
                material=material,
                density=self.umbrella_density,
            )
            builder.add_cylinder_visual(pose=pose, radius=radius, half_length=half, material=colour)
        builder.set_initial_pose(sapien.Pose(p=[0.0, 0.0, self.floor_thickness]))
        return builder.build(name="umbrella")

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict[str, Any]) -> None:
        super()._initialize_episode(env_idx, options)
        with torch.device(self.device):
            b = len(env_idx)
            # The same noise as TableSceneBuilder puts on ManiSkill's usual start pose.
            dof = len(self.robot_start_qpos)
            if self._enhanced_determinism:
                noise = self._batched_episode_rng[env_idx].normal(
                    0, self.robot_init_qpos_noise, dof
                )
            else:
                noise = self._episode_rng.normal(0, self.robot_init_qpos_noise, (b, dof))
            qpos = np.array(self.robot_start_qpos) + noise
            qpos[:, -2:] = 0.04
            self.agent.reset(qpos)

            xyz = torch.zeros((b, 3))
            half = torch.tensor(self.stand_spawn_half_size)
            xyz[:, :2] = (torch.rand((b, 2)) * 2 - 1) * half
            xyz[:, 0] += self.stand_spawn_center[0]
            xyz[:, 1] += self.stand_spawn_center[1]
            stand_yaw = (torch.rand(b) * 2 - 1) * (math.pi / 4)
            self.stand.set_pose(Pose.create_from_pq(p=xyz, q=yaw_to_quat(stand_yaw)))

            umbrella_xyz = xyz.clone()
            umbrella_xyz[:, :2] += (torch.rand((b, 2)) * 2 - 1) * self.umbrella_xy_noise
            umbrella_xyz[:, 2] = self.floor_thickness + 1e-4
            yaw = (torch.rand(b) * 2 - 1) * math.pi
            self.umbrella.set_pose(Pose.create_from_pq(p=umbrella_xyz, q=yaw_to_quat(yaw)))
            self.umbrella.set_linear_velocity(torch.zeros((b, 3)))
            self.umbrella.set_angular_velocity(torch.zeros((b, 3)))

    def _umbrella_point(self, local_z: float) -> torch.Tensor:
        """(N, 3) world position of the point ``local_z`` along the umbrella's axis."""
        pose = self.umbrella.pose
        offset = torch.tensor([0.0, 0.0, local_z], device=self.device, dtype=torch.float32)
        rotated: torch.Tensor = quaternion_apply(pose.q, offset.expand(pose.p.shape[0], 3))
        origin: torch.Tensor = pose.p
        return origin + rotated

    @property
    def handle_pos(self) -> torch.Tensor:
        """(N, 3) world position of the handle's centre."""
        return self._umbrella_point(self.handle_center_z)

    def evaluate(self) -> dict[str, torch.Tensor]:
        bottom_height = self.umbrella.pose.p[:, 2]
        clearance = bottom_height - self.stand_height
        is_umbrella_out = clearance >= self.clear_margin
        is_umbrella_grasped = self.agent.is_grasping(self.umbrella)
        return {
            "success": is_umbrella_out & is_umbrella_grasped,
            "is_umbrella_out": is_umbrella_out,
            "is_umbrella_grasped": is_umbrella_grasped,
            "bottom_height": bottom_height,
            "clearance": clearance,
        }

    def _get_obs_task_state(self, info: dict[str, Any]) -> dict[str, torch.Tensor]:
        handle = self.handle_pos
        return dict(
            umbrella_pose=self.umbrella.pose.raw_pose,
            stand_pose=self.stand.pose.raw_pose,
            handle_pos=handle,
            tcp_to_handle_pos=handle - self.agent.tcp.pose.p,
        )

    def compute_dense_reward(
        self, obs: Any, action: torch.Tensor, info: dict[str, Any]
    ) -> torch.Tensor:
        tcp_to_handle = torch.linalg.norm(self.handle_pos - self.agent.tcp.pose.p, axis=1)
        reward: torch.Tensor = 1 - torch.tanh(5 * tcp_to_handle)
        is_grasped = info["is_umbrella_grasped"].float()
        reward = reward + is_grasped
        rise = info["bottom_height"] - self.floor_thickness
        needed = self.stand_height + self.clear_margin - self.floor_thickness
        reward = reward + 2 * torch.clamp(rise / needed, 0.0, 1.0) * is_grasped
        reward[info["success"]] = self.max_dense_reward
        return reward


def _along_umbrella(column: int) -> Callable[[TaskState], torch.Tensor]:
    """A point on the shaft at the height ``umbrella_dims[:, column]`` above the tip."""
    return lambda state: local_point(z=state["umbrella_dims"][:, column : column + 1])


def _side_approach(state: TaskState) -> torch.Tensor:
    """A world direction (robot -> stand, tilted down) expressed in the stand's frame."""
    stand_pose = state.object_pose("Stand")
    towards = stand_pose[:, :3] - state["robot_base"].to(stand_pose)
    horizontal = normalize(towards[:, :2]) * math.cos(_SIDE_TILT)
    down = torch.full_like(towards[:, :1], -math.sin(_SIDE_TILT))
    world = torch.cat([horizontal, down], dim=-1)
    return quat_apply(quat_conjugate(stand_pose[:, 3:7]), world)


UMBRELLA = TaskObject(
    "Umbrella",
    "a closed umbrella standing upright in the umbrella stand: a long thin shaft with the folded "
    "canopy around its lower part and a straight cylindrical handle, 3 cm thick and 6 cm long, at "
    "its top, sticking out of the stand",
    Role.GRASPABLE,
    keypoints={
        "handle": Part("centre of the handle", _along_umbrella(2)),
        "handle_top": Part(
            "top end of the handle, the umbrella's highest point", _along_umbrella(0)
        ),
        "centroid": Part("middle of the umbrella, halfway along its shaft", _along_umbrella(3)),
        "tip": Part("bottom end of the umbrella, resting on the stand's floor"),
    },
    axes={
        "shaft_axis": Part(
            "along the shaft from the tip to the handle (up while it stands)", Z_AXIS
        ),
        "handle_axis": Part("horizontal, across the handle", X_AXIS),
        "cross_axis": Part("horizontal, across the handle, perpendicular to handle_axis", Y_AXIS),
    },
    actor="umbrella",
)
STAND = TaskObject(
    "Stand",
    "an umbrella stand fixed on the table: a square tube 10 cm tall and 5 cm wide inside, open at "
    "the top",
    Role.FIXED,
    keypoints={
        "centroid": Part("centre of the stand's base on the table"),
        "opening": Part(
            "centre of the stand's opening, at the top of the tube",
            lambda s: local_point(z=s["stand_height"]),
        ),
        "above": Part(
            "a point 6 cm above the centre of the opening, clear of the stand",
            lambda s: local_point(z=s["stand_height"] + _ABOVE_OPENING),
        ),
    },
    axes={
        "z_axis": Part("the tube's vertical axis, pointing up", Z_AXIS),
        "x_axis": Part("horizontal, normal to one of the tube's walls", X_AXIS),
        "side_approach": Part(
            "from the robot towards the stand, horizontal but tilted "
            f"{_SIDE_TILT_DEG:g} degrees downwards: the direction in which a gripper reaches the "
            "stand's contents from the robot's side",
            _side_approach,
        ),
    },
    actor="stand",
)


@register_adapter
class TakeUmbrellaOutOfUmbrellaStandAdapter(TaskAdapter):
    """Umbrella (graspable, by its handle) and Stand (fixed); the plan lifts it out of the stand."""

    task_id = TASK_ID
    maniskill_id = TASK_ID
    instruction = INSTRUCTION
    default_episode_steps = EPISODE_STEPS
    objects = (UMBRELLA, STAND)
    grasp_info_keys = {"Umbrella": "is_umbrella_grasped"}

    def profile(self) -> TaskProfile:
        # The pick's retreat runs back along the approach: for a side grasp that would drag the
        # umbrella sideways against the stand's rim, so the pick only closes and holds the handle
        # and the transport does the lifting (straight up, out of the stand).
        return profile_with(60, primitive_params={"pick": {"lift_distance": 0.0}})

    def extra_fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        return (("umbrella_dims", (4,)), ("stand_height", (1,)), ("robot_base", (3,)))

    def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
        n = env.num_envs
        dims = [env.length, env.handle_bottom_z, env.handle_center_z, env.length / 2]
        return {
            "umbrella_dims": torch.tensor(dims, device=env.device).expand(n, 4).clone(),
            "stand_height": torch.full((n, 1), float(env.stand_height), device=env.device),
            "robot_base": env.agent.robot.pose.p.reshape(n, 3),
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
            "object": "Umbrella",
            "alternatives": [
                {
                    "description": "grasp the handle from the top, the gripper pointing down",
                    "spec": {
                        "position": "Umbrella.handle",
                        "z_axis": "ABSOLUTE_VERTICAL",
                        "x_axis": "DEFAULT",
                    },
                },
                {
                    "description": "grasp the handle from the side, the gripper reaching in from "
                    "the robot's side with its jaws along the shaft",
                    "spec": {
                        "position": "Umbrella.handle",
                        "z_axis": "Stand.side_approach",
                        "x_axis": "Umbrella.shaft_axis",
                    },
                },
            ],
        },
        {
            "name": "transport",
            "object": "Umbrella",
            "target": "Stand",
            "mode": "DEFAULT",
            "alternatives": [
                {
                    "description": "lift the umbrella straight up until its tip is clear above "
                    "the stand",
                    "spec": {
                        "object_keypoint": "Umbrella.tip",
                        "target_keypoint": "Stand.above",
                        "aligned_axes": [],
                        "approach_axis": "ABSOLUTE_VERTICAL",
                        "offset": 0.0,
                    },
                }
            ],
        },
    ],
}
