"""PutBoxInCupboard-v1: RLBench's "put box in cupboard" (the LGRL paper's motivating task), rebuilt
in ManiSkill3 from code.

A tall food box stands on the table; a cupboard fixed to the table has a shelf compartment whose
opening faces the robot. The compartment is just tall enough for the box standing upright with a
hand beside it: a box held from above (the hand on top of it) does not pass the opening, and a box
laid on its side breaks the task's tilt limit. Neither the limit nor the penalty for touching the
cupboard is told to the planner (they are the adapter's external reward), so the plan's LLM-only
policy, choosing uniformly among its 2 x 2 affordances, mostly fails, and LGRL's critic has to
learn the one combination that works: a side grasp and an upright placement.

The file is a complete lgrl task, written against lgrl's public interface only: the ManiSkill env
class, its adapter and its plan.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import sapien
import sapien.physx
import sapien.render
import torch
from mani_skill.utils.geometry.rotation_conversions import quaternion_apply, quaternion_invert
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.actor import Actor
from mani_skill.utils.structs.pose import Pose

from lgrl.envs import register_adapter
from lgrl.envs.adapters import TaskAdapter
from lgrl.envs.profile import TaskProfile, profile_with
from lgrl.envs.scene import Role
from lgrl.envs.state import TaskState
from lgrl.envs.task_object import X_AXIS, Y_AXIS, Z_AXIS, Part, TaskObject, local_point
from lgrl.geometry import yaw_to_quat
from lgrl.planning.schemas import LGRL_REFERENCE_PROVENANCE
from lgrl.residual.rewards import RewardConfig
from lgrl.tasks.base import TableTopTask
from lgrl.text2reward.task_notes import RewardNotes, register_reward_notes

TASK_ID = "PutBoxInCupboard-v1"
#: The one statement of the task, for the planners and the plan below.
INSTRUCTION = "Put the box in the cupboard."
#: ManiSkill's episode length for the env (lgrl's own is the profile's).
EPISODE_STEPS = 150


def _uniform(b: int, low: float, high: float) -> torch.Tensor:
    return low + torch.rand(b) * (high - low)


@register_env(TASK_ID, max_episode_steps=EPISODE_STEPS)
class PutBoxInCupboardEnv(TableTopTask):
    """**Task Description:**
    Put the food box into the cupboard: pick up a tall box standing on the table with the Panda
    robot and set it down upright inside the cupboard's shelf compartment, through the opening
    that faces the robot. The box is a free, dynamic cuboid (4 x 6 x 14 cm, its long axis
    vertical); the cupboard is fixed to the table (kinematic) and built from boxes: a shelf floor,
    two side walls, a back wall and a top. Its opening is ``opening_height`` (16 cm) tall: the box
    standing (14 cm) fits with a hand beside it, a hand on top of the box does not.

    Frames: the box's origin is its centre; its local z-axis is its long (height) axis, x its
    depth (4 cm) and y its width (6 cm). The cupboard's origin is the centre of the shelf's
    surface inside the compartment (``shelf_height`` above the table); its local +x-axis points
    from the opening into the cupboard, z up. The compartment spans ``interior_depth`` x
    ``interior_width`` x ``opening_height`` above its origin.

    Layout: the cupboard stands at the robot's left, its opening facing the robot's workspace
    (world -y), and the box stands in front of the robot, between the robot's rest pose and the
    cupboard. (A horizontal gripper pointing straight away from the robot, at the height of a box
    on the table, is out of the Panda's reach from ManiSkill's rest pose: its sixth joint hits its
    limit. A horizontal gripper pointing to the robot's left is within reach.)

    **Randomizations:**
    - the box's xy position is sampled uniformly in [-0.04, 0.04] x [0.08, 0.12], its yaw in
      pi/2 + [-pi/8, pi/8] (its wide faces towards the cupboard's opening)
    - the cupboard's shelf centre is sampled uniformly in [-0.03, 0.03] x [0.26, 0.30]; its yaw
      is pi/2 (the opening faces -y)
    - the robot's joints get Gaussian noise (std ``robot_init_qpos_noise``) around ``rest_qpos``

    **Success Conditions:**
    - the box's centre is inside the compartment, and
    - the box is upright: its long axis within ``tilt_limit`` (20 degrees) of vertical, and
    - the robot does not grasp the box, and
    - the box is static
    """

    # Box, metres: half extents along its depth (x), width (y) and height (z) axes.
    box_half_size: tuple[float, float, float] = (0.02, 0.03, 0.07)
    box_density: float = 300.0  # kg/m^3: ~0.1 kg, a cereal box
    box_friction: float = 1.0
    # Cupboard, metres.
    interior_depth: float = 0.14
    interior_width: float = 0.26
    opening_height: float = 0.16
    shelf_height: float = 0.02  # the shelf's surface above the table
    wall_thickness: float = 0.015
    top_thickness: float = 0.03
    # Task.
    tilt_limit: float = math.radians(20.0)
    #: xy ranges of the box's centre and of the cupboard's shelf centre, and their yaws. The
    #: cupboard stands at the robot's left with its opening towards the robot's workspace (-y);
    #: the box stands in front of the robot with its wide faces towards the opening.
    box_spawn: tuple[tuple[float, float], tuple[float, float]] = ((-0.04, 0.04), (0.08, 0.12))
    box_yaw: float = math.pi / 2
    box_yaw_noise: float = math.pi / 8
    cupboard_spawn: tuple[tuple[float, float], tuple[float, float]] = ((-0.03, 0.03), (0.26, 0.30))
    cupboard_yaw: float = math.pi / 2
    #: Rest pose of the arm: ManiSkill's table pose with the hand tilted towards the cupboard
    #: (joint 5 +0.4) and pitched forward (joint 6 +0.3). lgrl's pick signs a named horizontal
    #: axis by the gripper's current axes; pointing the fingers a little to the left and the jaws
    #: a little up makes "approach along the box's depth axis" mean from the robot's side, wrist
    #: above, whatever the joint noise.
    rest_qpos: tuple[float, ...] = (
        0.0,
        math.pi / 8,
        0.0,
        -math.pi * 5 / 8,
        0.4,
        math.pi * 3 / 4 + 0.3,
        math.pi / 4,
        0.04,
        0.04,
    )
    #: Contact force (N) between a robot link and the cupboard that counts as touching it.
    contact_force_threshold: float = 1e-3
    # Cameras (world frame, m) and the dense reward's largest value (see TableTopTask).
    base_camera_eye = (-0.3, 0.0, 0.6)
    base_camera_target = (0.1, 0.0, 0.05)
    render_camera_eye = (-0.2, 0.6, 0.45)
    render_camera_target = (0.12, 0.0, 0.08)
    max_dense_reward = 6.0

    def _load_scene(self, options: dict[str, Any]) -> None:
        super()._load_scene(options)
        self.box = self._build_box()
        self.cupboard = self._build_cupboard()
        self._robot_links = list(self.agent.robot.get_links())

    def _build_box(self) -> Actor:
        builder = self.scene.create_actor_builder()
        material = sapien.physx.PhysxMaterial(
            static_friction=self.box_friction, dynamic_friction=self.box_friction, restitution=0.0
        )
        half = list(self.box_half_size)
        builder.add_box_collision(half_size=half, material=material, density=self.box_density)
        colour = sapien.render.RenderMaterial(base_color=[0.9, 0.55, 0.1, 1.0])
        builder.add_box_visual(half_size=half, material=colour)
        builder.set_initial_pose(sapien.Pose(p=[0.0, 0.3, half[2]]))
        return builder.build(name="box")

    def _build_cupboard(self) -> Actor:
        """Floor, side walls, back and top, in the cupboard frame (origin: the shelf's centre)."""
        builder = self.scene.create_actor_builder()
        wood = sapien.render.RenderMaterial(base_color=[0.55, 0.38, 0.22, 1.0])
        d, w, h = self.interior_depth / 2, self.interior_width / 2, self.opening_height
        t, s = self.wall_thickness, self.shelf_height
        top_z = h + self.top_thickness
        parts = [
            # shelf floor (from the table up to the shelf surface)
            ((0.0, 0.0, -s / 2), (d + t, w + t, s / 2)),
            # side walls (full height)
            ((t / 2, w + t / 2, (top_z - s) / 2), (d + t / 2, t / 2, (top_z + s) / 2)),
            ((t / 2, -w - t / 2, (top_z - s) / 2), (d + t / 2, t / 2, (top_z + s) / 2)),
            # back wall
            ((d + t / 2, 0.0, (top_z - s) / 2), (t / 2, w, (top_z + s) / 2)),
            # top, over the opening
            ((t / 2, 0.0, h + self.top_thickness / 2), (d + t / 2, w, self.top_thickness / 2)),
        ]
        for centre, half in parts:
            pose = sapien.Pose(p=list(centre))
            builder.add_box_collision(pose=pose, half_size=list(half))
            builder.add_box_visual(pose=pose, half_size=list(half), material=wood)
        builder.set_initial_pose(sapien.Pose(p=[0.2, -0.2, s]))
        return builder.build_kinematic(name="cupboard")

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict[str, Any]) -> None:
        super()._initialize_episode(env_idx, options)
        with torch.device(self.device):
            b = len(env_idx)
            rest = torch.tensor(self.rest_qpos)
            qpos = rest + torch.randn((b, 9)) * self.robot_init_qpos_noise
            qpos[:, -2:] = 0.04
            self.agent.reset(qpos)

            (bx, by) = self.box_spawn
            box_xyz = torch.zeros((b, 3))
            box_xyz[:, 0] = _uniform(b, *bx)
            box_xyz[:, 1] = _uniform(b, *by)
            box_xyz[:, 2] = self.box_half_size[2]
            box_yaw = self.box_yaw + _uniform(b, -self.box_yaw_noise, self.box_yaw_noise)
            self.box.set_pose(Pose.create_from_pq(p=box_xyz, q=yaw_to_quat(box_yaw)))
            self.box.set_linear_velocity(torch.zeros((b, 3)))
            self.box.set_angular_velocity(torch.zeros((b, 3)))

            (cx, cy) = self.cupboard_spawn
            shelf = torch.zeros((b, 3))
            shelf[:, 0] = _uniform(b, *cx)
            shelf[:, 1] = _uniform(b, *cy)
            shelf[:, 2] = self.shelf_height
            cupboard_q = yaw_to_quat(torch.full((b,), self.cupboard_yaw))
            self.cupboard.set_pose(Pose.create_from_pq(p=shelf, q=cupboard_q))

    # ------------------------------------------------------------------ measurements
    def box_in_cupboard_frame(self) -> torch.Tensor:
        """(N, 3) the box's centre in the cupboard frame."""
        pose = self.cupboard.pose
        rel: torch.Tensor = quaternion_apply(quaternion_invert(pose.q), self.box.pose.p - pose.p)
        return rel

    def box_tilt(self) -> torch.Tensor:
        """(N,) angle (rad) between the box's long axis and the world vertical."""
        up = torch.tensor([0.0, 0.0, 1.0], device=self.device).expand(self.num_envs, 3)
        axis: torch.Tensor = quaternion_apply(self.box.pose.q, up)
        return torch.acos(axis[:, 2].clamp(-1.0, 1.0))

    def robot_cupboard_force(self) -> torch.Tensor:
        """(N,) largest contact force (N) between any robot link and the cupboard."""
        forces = [
            torch.linalg.norm(self.scene.get_pairwise_contact_forces(link, self.cupboard), dim=1)
            for link in self._robot_links
        ]
        return torch.stack(forces, dim=1).amax(dim=1)

    def evaluate(self) -> dict[str, torch.Tensor]:
        rel = self.box_in_cupboard_frame()
        is_box_inside = (
            (rel[:, 0].abs() < self.interior_depth / 2)
            & (rel[:, 1].abs() < self.interior_width / 2)
            & (rel[:, 2] > 0.0)
            & (rel[:, 2] < self.opening_height)
        )
        tilt = self.box_tilt()
        is_box_upright = tilt < self.tilt_limit
        is_box_grasped = self.agent.is_grasping(self.box)
        is_box_static = self.box.is_static(lin_thresh=1e-2, ang_thresh=0.5)
        contact = self.robot_cupboard_force() > self.contact_force_threshold
        return {
            "success": is_box_inside & is_box_upright & ~is_box_grasped & is_box_static,
            "is_box_inside": is_box_inside,
            "is_box_upright": is_box_upright,
            "is_box_grasped": is_box_grasped,
            "is_box_static": is_box_static,
            "box_tilt": tilt,
            "robot_cupboard_contact": contact,
        }

    def _get_obs_task_state(self, info: dict[str, Any]) -> dict[str, torch.Tensor]:
        return dict(
            box_pose=self.box.pose.raw_pose,
            cupboard_pose=self.cupboard.pose.raw_pose,
            tcp_to_box_pos=self.box.pose.p - self.agent.tcp.pose.p,
            box_to_shelf_pos=self.cupboard.pose.p - self.box.pose.p,
        )

    def compute_dense_reward(
        self, obs: Any, action: torch.Tensor, info: dict[str, Any]
    ) -> torch.Tensor:
        tcp_to_box = torch.linalg.norm(self.box.pose.p - self.agent.tcp.pose.p, axis=1)
        reward: torch.Tensor = 1 - torch.tanh(5 * tcp_to_box)
        is_grasped = info["is_box_grasped"].float()
        reward = reward + is_grasped
        goal = self.cupboard.pose.p.clone()
        goal[:, 2] += self.box_half_size[2]
        box_to_goal = torch.linalg.norm(goal - self.box.pose.p, axis=1)
        reward = reward + 2 * (1 - torch.tanh(5 * box_to_goal)) * is_grasped
        upright = info["is_box_upright"].float()
        reward = reward + info["is_box_inside"].float() * upright * (2 - is_grasped)
        reward = reward - info["robot_cupboard_contact"].float()
        reward[info["success"]] = self.max_dense_reward
        return reward


#: Where fingers closing around the box's top end hold it: this far below its top face (m).
_UPPER_PART_DEPTH = 0.04
#: A box set down this far above the shelf's surface does not scrape it (m).
_SHELF_CLEARANCE = 0.005


def _box_point(below_top: float | None) -> Callable[[TaskState], torch.Tensor]:
    """A point on the box's long axis ``below_top`` metres below its top face (None: the centre of
    its bottom face)."""

    def offset(state: TaskState) -> torch.Tensor:
        hz = state["box_half_size"][:, 2:3]
        return local_point(z=-hz if below_top is None else hz - below_top)

    return offset


def _compartment_centre(state: TaskState) -> torch.Tensor:
    return local_point(z=state["cupboard_size"][:, 2:3] / 2)


def _compartment_opening(state: TaskState) -> torch.Tensor:
    size = state["cupboard_size"]
    return local_point(x=-size[:, 0:1] / 2, z=size[:, 2:3] / 2)


# The tilt limit and the penalties are deliberately not mentioned: the planner is not told the
# constraints the residual learns from its penalties (external_reward).
BOX = TaskObject(
    "Box",
    "a tall food box (4 cm deep, 6 cm wide, 14 cm high) standing upright on the table",
    Role.GRASPABLE,
    keypoints={
        "centroid": Part("centre of the box"),
        "top": Part("centre of the box's top face", _box_point(0.0)),
        "upper_part": Part(
            "a point on the box's long axis 4 cm below its top face, where fingers closing around "
            "the top end of the box hold it",
            _box_point(_UPPER_PART_DEPTH),
        ),
        "bottom": Part("centre of the box's bottom face", _box_point(None)),
    },
    axes={
        "height_axis": Part(
            "the box's long axis, from its bottom to its top (up while it stands)", Z_AXIS
        ),
        "width_axis": Part("horizontal while it stands, along its 6 cm width", Y_AXIS),
        "depth_axis": Part(
            "horizontal while it stands, along its 4 cm depth: the normal of its two wide faces, "
            "one of which faces the cupboard",
            X_AXIS,
        ),
    },
    actor="box",
)
CUPBOARD = TaskObject(
    "Cupboard",
    "a cupboard fixed on the table, with a shelf compartment whose opening faces the robot",
    Role.FIXED,
    keypoints={
        "shelf": Part(
            "centre of the shelf's surface inside the compartment", (0.0, 0.0, _SHELF_CLEARANCE)
        ),
        "inside": Part("centre of the compartment (halfway up the opening)", _compartment_centre),
        "opening": Part(
            "centre of the compartment's opening (its front face)", _compartment_opening
        ),
    },
    axes={
        "insertion_axis": Part(
            "horizontal, from the opening into the cupboard (away from the robot)", X_AXIS
        ),
        "vertical_axis": Part("the cupboard's vertical axis, pointing up", Z_AXIS),
        "width_axis": Part("horizontal, along the opening's width (side to side)", Y_AXIS),
    },
    actor="cupboard",
)


@register_adapter
class PutBoxInCupboardAdapter(TaskAdapter):
    """Box (graspable) and Cupboard (fixed); the plan offers 2 grasps x 2 placements."""

    task_id = TASK_ID
    maniskill_id = TASK_ID
    instruction = INSTRUCTION
    default_episode_steps = EPISODE_STEPS
    objects = (BOX, CUPBOARD)
    grasp_info_keys = {"Box": "is_box_grasped"}
    #: Penalties (per control step) of the external reward.
    tilt_penalty = 2.0
    contact_penalty = 1.0

    #: evaluate() measures both every step (a contact query per robot link): read, not redone.
    extra_info_keys = {"box_tilt": "box_tilt", "robot_cupboard_contact": "robot_cupboard_contact"}

    def profile(self) -> TaskProfile:
        # γ = 0.99: whether a grasp can pass the opening shows 60-100 steps after it is chosen,
        # beyond the 20-step horizon of TD3's default 0.95 (there the critic preferred the top
        # grasp, whose approach is shorter, and the selector's side-pick probability fell to 0.25).
        # The success bonus grows with the horizon: a transport pays up to 2 per step, so holding
        # the box short of the shelf for ever is worth 2 / (1 - γ) = 200 at γ = 0.99, more than the
        # default bonus of 100 (with γ = 0.95 it is worth 40). 500 keeps the reference's ratio,
        # 100 : 40.
        return profile_with(
            150,
            primitive_params={
                "pick": {"pre_grasp_distance": 0.12},
                "transport": {"pre_place_distance": 0.14},
            },
            discount=0.99,
            reward=RewardConfig(success_bonus=500.0),
        )

    def extra_fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        return (
            ("box_half_size", (3,)),
            ("cupboard_size", (3,)),
            ("box_tilt", (1,)),
            ("tilt_limit", (1,)),
            ("robot_cupboard_contact", (1,)),
        )

    def read_extra(self, env: Any) -> dict[str, torch.Tensor]:
        n, device = env.num_envs, env.device
        size = (env.interior_depth, env.interior_width, env.opening_height)
        return {
            "box_half_size": torch.tensor(env.box_half_size, device=device).expand(n, 3),
            "cupboard_size": torch.tensor(size, device=device).expand(n, 3),
            "tilt_limit": torch.full((n, 1), float(env.tilt_limit), device=device),
        }

    def external_reward(self, state: TaskState) -> torch.Tensor:
        """Penalties the planner is not told about: the box tilted beyond the task's limit, and
        any robot link touching the cupboard."""
        tilted = (state["box_tilt"] > state["tilt_limit"]).float().reshape(-1)
        contact = state["robot_cupboard_contact"].float().reshape(-1)
        return -(self.tilt_penalty * tilted + self.contact_penalty * contact)

    def plan_data(self) -> dict[str, Any]:
        return PLAN


#: Pick and transport alternatives, by index in PLAN (for tests and evaluation scripts).
SIDE_GRASP, TOP_GRASP = 0, 1
UPRIGHT_PLACEMENT, LYING_PLACEMENT = 0, 1

#: The shipped plan: authored by the lgrl developers from the scene above, not LLM output.
PLAN: dict[str, Any] = {
    "format": 1,
    "task": TASK_ID,
    "instruction": INSTRUCTION,
    "provenance": dict(LGRL_REFERENCE_PROVENANCE),
    "primitives": [
        {
            "name": "pick",
            "object": "Box",
            "alternatives": [
                {
                    "description": "grasp the box from the side at its middle, gripper horizontal",
                    "spec": {
                        "position": "Box.centroid",
                        "z_axis": "Box.depth_axis",
                        "x_axis": "Box.height_axis",
                    },
                },
                {
                    "description": "grasp the box from above around its top end",
                    "spec": {
                        "position": "Box.upper_part",
                        "z_axis": "ABSOLUTE_VERTICAL",
                        "x_axis": "Box.depth_axis",
                    },
                },
            ],
        },
        {
            "name": "transport",
            "object": "Box",
            "target": "Cupboard",
            "mode": "PLACE",
            "alternatives": [
                {
                    "description": (
                        "place the box vertically: standing on the shelf, pushed in through the "
                        "opening"
                    ),
                    "spec": {
                        "object_keypoint": "Box.bottom",
                        "target_keypoint": "Cupboard.shelf",
                        "aligned_axes": [
                            ["Box.height_axis", "Cupboard.vertical_axis"],
                            ["Box.depth_axis", "Cupboard.insertion_axis"],
                        ],
                        "approach_axis": "Cupboard.insertion_axis",
                        "offset": 0.0,
                    },
                },
                {
                    "description": (
                        "place the box horizontally: lying on its side across the shelf, pushed "
                        "in through the opening"
                    ),
                    "spec": {
                        "object_keypoint": "Box.centroid",
                        "target_keypoint": "Cupboard.inside",
                        "aligned_axes": [["Box.height_axis", "Cupboard.width_axis"]],
                        "approach_axis": "Cupboard.insertion_axis",
                        "offset": 0.0,
                    },
                },
            ],
        },
    ],
}

#: Not shown to a Text2Reward LLM either: the penalties are hidden from every planner.
register_reward_notes(
    TASK_ID, RewardNotes(hidden_fields=("box_tilt", "tilt_limit", "robot_cupboard_contact"))
)
