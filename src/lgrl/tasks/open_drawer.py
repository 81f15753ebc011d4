"""OpenDrawer-v1: RLBench's "open drawer" rebuilt in ManiSkill3 from primitives.

Everything is built from boxes in code (no asset downloads). The cabinet is an articulation: a
fixed root (the cabinet's body: plinth, top, side walls and back) and one link, the drawer (an
open box with a front panel and a vertical bar handle), on a prismatic joint that slides it out of
the cabinet's front, towards the robot.

The handle is grasped from above. A horizontal grasp (gripper z along the drawer's pull axis) is
out of the Panda's reach at a tabletop cabinet's height: pointing the hand horizontally within
~0.25 m of the table needs wrist joint 6 beyond its 3.75 rad limit, unless the arm twists into
configurations that ``pd_ee_delta_pose``'s local IK does not reach from the rest pose. A short
vertical bar lets the open fingers straddle it from above and close across it.

The file is a complete lgrl task, written only against lgrl's public interface, the way a user's
task file is (see ``docs/adding-a-task.md``): the ManiSkill env class, its adapter and its plan.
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
from mani_skill.utils.structs.articulation import Articulation
from mani_skill.utils.structs.link import Link
from mani_skill.utils.structs.pose import Pose

from lgrl.envs import register_adapter
from lgrl.envs.adapters import TaskAdapter
from lgrl.envs.profile import TaskProfile, profile_with
from lgrl.envs.scene import Joint, Role
from lgrl.envs.task_object import Z_AXIS, Part, TaskObject
from lgrl.geometry import yaw_to_quat
from lgrl.planning.schemas import LGRL_REFERENCE_PROVENANCE
from lgrl.tasks.base import TableTopTask

Vec3 = tuple[float, float, float]

#: Success: the drawer is open by at least this far (m).
OPEN_DISTANCE = 0.10
#: The plan pulls the handle this far beyond the success distance (m), so that the drawer is
#: open by more than ``OPEN_DISTANCE`` when the PD controller settles short of its goal.
OPEN_MARGIN = 0.03

#: The drawer's joint frame in the cabinet (and in the drawer): a half turn about z, so that the
#: prismatic joint's axis (the joint frame's +x) is the cabinet's -x, out of its front face.
_JOINT_FRAME = sapien.Pose(q=[0.0, 0.0, 0.0, 1.0])


def _box(lo: Vec3, hi: Vec3) -> tuple[sapien.Pose, list[float]]:
    """Pose and half size of the axis-aligned box spanning corners ``lo`` and ``hi``."""
    centre = [(a + b) / 2 for a, b in zip(lo, hi, strict=True)]
    half = [(b - a) / 2 for a, b in zip(lo, hi, strict=True)]
    return sapien.Pose(p=centre), half


TASK_ID = "OpenDrawer-v1"
#: The one statement of the task, for the planners and the plan below.
INSTRUCTION = "Open the drawer."
#: ManiSkill's episode length for the env (lgrl's own is the profile's).
EPISODE_STEPS = 50


@register_env(TASK_ID, max_episode_steps=EPISODE_STEPS)
class OpenDrawerEnv(TableTopTask):
    """**Task Description:**
    Open the drawer of a cabinet: grasp the short vertical bar handle on the drawer's front with
    the Panda robot and pull the drawer out of the cabinet. The cabinet is fixed to the table; the
    drawer slides on a prismatic joint (travel [0, ``drawer_travel``] m, with damping and friction
    so that it stays where it is left) along the cabinet's front normal, towards the robot.

    Frames: the cabinet's origin is the centre of its base, on the table (z = 0); its front face
    (with the drawer) is at local x = -``cabinet_depth`` / 2 and faces the robot at yaw 0, so the
    drawer opens along the cabinet's local -x-axis. The drawer link's frame coincides with the
    cabinet's when the drawer is closed and translates along -x by the joint position ``q`` (m).
    The handle's centre sits at ``handle_offset`` in the drawer frame.

    **Randomizations:**
    - the cabinet's xy position is sampled uniformly in [-0.03, 0.03] x [-0.1, 0.1] around
      ``cabinet_spawn_center`` (in front of the robot; the handle stays within 0.72 m of the
      robot's base, where the gripper reaches it pointing down)
    - the cabinet's yaw is sampled uniformly in [-``cabinet_yaw_noise``, ``cabinet_yaw_noise``]
    - the drawer starts closed (q = 0); the robot starts in ManiSkill's table rest pose, each
      joint perturbed by N(0, ``robot_init_qpos_noise``)

    **Success Conditions:**
    - the drawer is open by at least ``open_distance`` (0.10 m): its joint position q >= 0.10
    """

    # Cabinet body, in metres.
    cabinet_depth: float = 0.30  # along the cabinet's x (the drawer's travel direction)
    cabinet_width: float = 0.36
    cabinet_height: float = 0.24
    wall: float = 0.015
    slot_bottom: float = 0.06  # height of the plinth = the drawer slot's floor
    # Drawer (an open box inside the slot), in metres.
    clearance: float = 0.005  # gap between the drawer and the cabinet on every side
    drawer_depth: float = 0.24
    drawer_front_thickness: float = 0.018
    drawer_side_height: float = 0.10
    drawer_travel: float = 0.20  # joint limit
    # Handle: a vertical bar held off the front panel by two short mounts.
    handle_standoff: float = 0.045  # bar centre in front of the drawer's front face
    handle_length: float = 0.06  # short enough to fit between the fingers below the palm
    handle_half_width: float = 0.008
    handle_mount_gap: float = 0.02  # each mount's centre above / below the bar's centre
    drawer_density: float = 400.0
    handle_friction: float = 1.0
    # Joint dynamics: damping (N s / m) and friction coefficient keep the drawer where it is.
    joint_damping: float = 8.0
    joint_friction: float = 0.1
    # Task.
    open_distance: float = OPEN_DISTANCE  # success threshold on the joint position
    cabinet_spawn_center: tuple[float, float] = (0.265, 0.0)
    cabinet_spawn_half_size: tuple[float, float] = (0.03, 0.10)
    cabinet_yaw_noise: float = math.pi / 12
    # Cameras (world frame, m) and the dense reward's largest value (see TableTopTask).
    base_camera_eye = (-0.3, 0.4, 0.5)
    base_camera_target = (0.1, 0.0, 0.1)
    render_camera_eye = (-0.4, 0.8, 0.6)
    render_camera_target = (0.1, 0.0, 0.12)
    max_dense_reward = 5.0

    # ------------------------------------------------------------------ geometry
    @property
    def handle_offset(self) -> Vec3:
        """The handle bar's centre in the drawer frame (= the cabinet frame when closed)."""
        front = -self.cabinet_depth / 2
        return (front - self.handle_standoff, 0.0, self._drawer_mid_height)

    @property
    def pull_direction(self) -> Vec3:
        """Unit direction the drawer opens along, in the cabinet frame (the joint's axis)."""
        axis = _JOINT_FRAME.to_transformation_matrix()[:3, 0]
        return (float(axis[0]), float(axis[1]), float(axis[2]))

    def handle_in_cabinet(self, opening: float) -> Vec3:
        """Where the handle's centre is, in the cabinet frame, with the drawer open by
        ``opening`` m: the closed position moved along the joint's axis."""
        offset, axis = self.handle_offset, self.pull_direction
        return (
            offset[0] + opening * axis[0],
            offset[1] + opening * axis[1],
            offset[2] + opening * axis[2],
        )

    @property
    def _drawer_mid_height(self) -> float:
        bottom = self.slot_bottom + self.clearance
        top = self.cabinet_height - self.wall - self.clearance
        return (bottom + top) / 2

    # ------------------------------------------------------------------ ManiSkill hooks
    def _load_scene(self, options: dict[str, Any]) -> None:
        super()._load_scene(options)
        self.cabinet = self._build_cabinet()
        self.drawer: Link = self.cabinet.links_map["drawer"]
        self.drawer_joint = self.cabinet.active_joints_map["drawer_joint"]
        self.drawer_joint.friction = self.joint_friction

    def _build_cabinet(self) -> Articulation:
        builder = self.scene.create_articulation_builder()
        wood = sapien.render.RenderMaterial(base_color=[0.55, 0.38, 0.24, 1.0], roughness=0.7)
        panel = sapien.render.RenderMaterial(base_color=[0.78, 0.66, 0.5, 1.0], roughness=0.6)
        steel = sapien.render.RenderMaterial(base_color=[0.2, 0.2, 0.22, 1.0], metallic=0.8)
        grip = sapien.physx.PhysxMaterial(
            static_friction=self.handle_friction,
            dynamic_friction=self.handle_friction,
            restitution=0.0,
        )

        d2, w2, h, t = (
            self.cabinet_depth / 2,
            self.cabinet_width / 2,
            self.cabinet_height,
            self.wall,
        )
        body = builder.create_link_builder()
        body.set_name("cabinet_body")
        parts: list[tuple[Vec3, Vec3]] = [
            ((-d2, -w2, 0.0), (d2, w2, self.slot_bottom)),  # plinth, the slot's floor
            ((-d2, -w2, h - t), (d2, w2, h)),  # top
            ((-d2, -w2, self.slot_bottom), (d2, -w2 + t, h - t)),  # right wall
            ((-d2, w2 - t, self.slot_bottom), (d2, w2, h - t)),  # left wall
            ((d2 - t, -w2 + t, self.slot_bottom), (d2, w2 - t, h - t)),  # back
        ]
        for lo, hi in parts:
            pose, half = _box(lo, hi)
            body.add_box_collision(pose=pose, half_size=half)
            body.add_box_visual(pose=pose, half_size=half, material=wood)

        drawer = builder.create_link_builder(body)
        drawer.set_name("drawer")
        c, f = self.clearance, self.drawer_front_thickness
        y2 = w2 - t - c  # the drawer's half width
        z0 = self.slot_bottom + c
        z_front = h - t - c
        z_side = z0 + self.drawer_side_height
        x_back = -d2 + self.drawer_depth
        drawer_parts: list[tuple[Vec3, Vec3, sapien.render.RenderMaterial]] = [
            ((-d2, -y2, z0), (-d2 + f, y2, z_front), panel),  # front panel, flush with the body
            ((-d2 + f, -y2, z0), (x_back, y2, z0 + 0.01), wood),  # bottom
            ((-d2 + f, -y2, z0), (x_back, -y2 + 0.01, z_side), wood),  # sides
            ((-d2 + f, y2 - 0.01, z0), (x_back, y2, z_side), wood),
            ((x_back - 0.01, -y2, z0), (x_back, y2, z_side), wood),  # back
        ]
        for lo, hi, material in drawer_parts:
            pose, half = _box(lo, hi)
            drawer.add_box_collision(pose=pose, half_size=half, density=self.drawer_density)
            drawer.add_box_visual(pose=pose, half_size=half, material=material)
        hx, _, hz = self.handle_offset
        hw = self.handle_half_width
        bar = (
            (hx - hw, -hw, hz - self.handle_length / 2),
            (hx + hw, hw, hz + self.handle_length / 2),
        )
        mounts = [
            ((-d2 - self.handle_standoff, -0.004, hz + s - 0.006), (-d2, 0.004, hz + s + 0.006))
            for s in (-self.handle_mount_gap, self.handle_mount_gap)
        ]
        for lo, hi in [bar, *mounts]:
            pose, half = _box(lo, hi)
            drawer.add_box_collision(
                pose=pose, half_size=half, material=grip, density=self.drawer_density
            )
            drawer.add_box_visual(pose=pose, half_size=half, material=steel)
        drawer.set_joint_name("drawer_joint")
        drawer.set_joint_properties(
            type="prismatic",
            limits=[[0.0, self.drawer_travel]],
            pose_in_parent=_JOINT_FRAME,
            pose_in_child=_JOINT_FRAME,
            friction=self.joint_friction,
            damping=self.joint_damping,
        )
        x0, y0 = self.cabinet_spawn_center
        builder.set_initial_pose(sapien.Pose(p=[x0, y0, 0.0]))
        cabinet: Articulation = builder.build(name="cabinet", fix_root_link=True)
        return cabinet

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict[str, Any]) -> None:
        super()._initialize_episode(env_idx, options)
        with torch.device(self.device):
            b = len(env_idx)
            xyz = torch.zeros((b, 3))
            half = torch.tensor(self.cabinet_spawn_half_size)
            xyz[:, :2] = (torch.rand((b, 2)) * 2 - 1) * half + torch.tensor(
                self.cabinet_spawn_center
            )
            yaw = (torch.rand(b) * 2 - 1) * self.cabinet_yaw_noise
            self.cabinet.set_pose(Pose.create_from_pq(p=xyz, q=yaw_to_quat(yaw)))
            self.cabinet.set_qpos(torch.zeros((b, 1)))
            self.cabinet.set_qvel(torch.zeros((b, 1)))

    # ------------------------------------------------------------------ task quantities
    @property
    def opening(self) -> torch.Tensor:
        """(N,) how far the drawer is open (its joint position, m)."""
        qpos: torch.Tensor = self.cabinet.get_qpos()
        return qpos[:, 0]

    @property
    def handle_pos(self) -> torch.Tensor:
        """(N, 3) world position of the handle bar's centre."""
        pose = self.drawer.pose
        offset = torch.tensor(self.handle_offset, device=self.device, dtype=torch.float32)
        rotated: torch.Tensor = quaternion_apply(pose.q, offset.expand(pose.p.shape[0], 3))
        centre: torch.Tensor = pose.p
        return centre + rotated

    def evaluate(self) -> dict[str, torch.Tensor]:
        opening = self.opening
        return {
            "success": opening >= self.open_distance,
            "is_drawer_grasped": self.agent.is_grasping(self.drawer),
            "drawer_opening": opening,
        }

    def _get_obs_task_state(self, info: dict[str, Any]) -> dict[str, torch.Tensor]:
        handle = self.handle_pos
        return dict(
            drawer_pose=self.drawer.pose.raw_pose,
            drawer_opening=self.opening.unsqueeze(-1),
            handle_pos=handle,
            tcp_to_handle_pos=handle - self.agent.tcp.pose.p,
        )

    def compute_dense_reward(
        self, obs: Any, action: torch.Tensor, info: dict[str, Any]
    ) -> torch.Tensor:
        tcp_to_handle = torch.linalg.norm(self.handle_pos - self.agent.tcp.pose.p, axis=1)
        reward: torch.Tensor = 1 - torch.tanh(5 * tcp_to_handle)
        is_grasped = info["is_drawer_grasped"].float()
        reward = reward + is_grasped
        open_fraction = torch.clamp(info["drawer_opening"] / self.open_distance, 0.0, 1.0)
        reward = reward + 2 * open_fraction
        reward[info["success"]] = self.max_dense_reward
        return reward


@register_adapter
class OpenDrawerAdapter(TaskAdapter):
    """Drawer (a jointed part, prismatic along its pull axis) and Cabinet (fixed); the plan grasps
    the handle and pulls the drawer out."""

    task_id = TASK_ID
    maniskill_id = TASK_ID
    instruction = INSTRUCTION
    default_episode_steps = EPISODE_STEPS
    objects = (
        TaskObject(
            "Drawer",
            "a closed drawer in the cabinet's front; a short vertical bar handle stands off its "
            "front panel, its top end free to be grasped from above",
            Role.JOINTED,
            keypoints={
                "handle": Part("centre of the handle bar on the drawer's front", "handle_offset")
            },
            axes={
                "pull_axis": Part(
                    "horizontal, out of the cabinet's front: the direction the drawer slides to "
                    "open",
                    "pull_direction",
                ),
                "handle_axis": Part("vertical, along the handle bar", Z_AXIS),
            },
            actor="drawer",
            joint=Joint("prismatic", "pull_axis", "the drawer slides along its pull axis"),
        ),
        TaskObject(
            "Cabinet",
            "a cabinet fixed on the table, its front (with the drawer) facing the robot",
            Role.FIXED,
            keypoints={
                "centroid": Part("centre of the cabinet's base on the table"),
                "handle_opened": Part(
                    "where the drawer's handle is once the drawer is pulled open by "
                    f"{OPEN_DISTANCE + OPEN_MARGIN:.2f} m",
                    "handle_opened",
                ),
            },
            axes={
                "front_axis": Part(
                    "horizontal, out of the cabinet's front face (the drawer's pull direction)",
                    "pull_direction",
                ),
                "z_axis": Part("vertical, pointing up", Z_AXIS),
            },
            actor="cabinet",
        ),
    )
    scene_notes = (
        "The handle is low (about 0.14 m above the table) and close to the robot: the "
        "gripper reaches it pointing down, not horizontally.",
    )
    grasp_info_keys = {"Drawer": "is_drawer_grasped"}

    def profile(self) -> TaskProfile:
        # The open fingers come down onto the bar from 10 cm above its centre (clear of its top
        # from the rest pose); the handle cannot be lifted, so no retreat after the grip (the
        # fingers would slide up the bar): the pick ends once they have held it for 3 steps.
        # The base policy opens the drawer in ~20 control steps.
        pick = {"pre_grasp_distance": 0.10, "lift_distance": 0.0, "hold_steps": 3}
        return profile_with(40, primitive_params={"pick": pick})

    def extra_fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        return (("handle_offset", (3,)), ("handle_opened", (3,)), ("pull_direction", (3,)))

    def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
        n = env.num_envs
        # The joint's axis in the cabinet frame gives where the handle goes.
        opened = env.handle_in_cabinet(float(env.open_distance) + OPEN_MARGIN)
        values = {
            "handle_offset": env.handle_offset,
            "handle_opened": opened,
            "pull_direction": env.pull_direction,
        }
        return {
            k: torch.tensor(v, dtype=torch.float32, device=env.device).expand(n, 3)
            for k, v in values.items()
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
            "object": "Drawer",
            "alternatives": [
                {
                    "description": "grasp the handle bar from above, the jaws along the pull "
                    "axis so that the fingers close across the bar",
                    "spec": {
                        "position": "Drawer.handle",
                        "z_axis": "ABSOLUTE_VERTICAL",
                        "x_axis": "Drawer.pull_axis",
                    },
                }
            ],
        },
        {
            "name": "transport",
            "object": "Drawer",
            "target": "Cabinet",
            "mode": "DEFAULT",
            "alternatives": [
                {
                    "description": "pull the handle straight out along the cabinet's front axis",
                    "spec": {
                        "object_keypoint": "Drawer.handle",
                        "target_keypoint": "Cabinet.handle_opened",
                        "aligned_axes": [],
                        "approach_axis": "Cabinet.front_axis",
                        "offset": 0.0,
                    },
                }
            ],
        },
    ],
}
