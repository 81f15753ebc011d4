"""ExploRLLM's letters-and-bowls tabletop in ManiSkill3: ``PlaceLetterInBowl-v1``, ``LettersToBowls-v1``.

Everything is built from code: a static table, thin letters made of box strokes
(:mod:`lgrl.explorllm.letters`), kinematic coloured bowls (a flat disc plus a ring wall of boxes) and
a floating kinematic suction cup. There is no arm: the paper's action space is one pick or one place
per RL step at a top-down position, so an arm's motion adds simulation time and no decision. This is
a documented simplification.

One RL step is one primitive. ``env.step(action)`` takes a float tensor ``(num_envs, 3)`` (or ``(3,)``)
holding ``(k, x, y)``: ``k < 0.5`` picks, ``k >= 0.5`` places, at world ``(x, y)`` in metres on the
table (table top at z = 0). ``env.unwrapped.execute(k, xy)`` runs the same primitives without the
observation and reward, and returns what happened.

- **pick(xy)** wakes the letters, puts the cup above ``xy`` and lowers it. PhysX reports contact pairs
  within the contact offset (2 cm) with their separation, so each lowering step (1 cm) checks the
  cup's contacts with letters whose normal is roughly vertical and, once one is within reach, lowers
  the cup by exactly that separation: the cup rests on the letter without pushing it. The touched
  letter is attached by a runtime drive whose limits are all zero (a fixed joint) and lifted to the
  carry height. A cup that reaches the table touched nothing: the pick failed (a *low-level error*).
  Over the centre of an O the cup (a 14 mm square) passes through the hole (radius 18 mm).
- **place(xy)** carries the held letter above ``xy``, lowers it the same way until the letter is about
  to touch something (table, bowl, another letter), removes the drive and lets physics settle.

The primitives run on the CPU simulator (``sim_backend="cpu"``, one env per process); runtime
drives and per-contact separations are not available on the GPU simulator. State accessors,
``evaluate`` and the camera helpers are batched torch code.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import sapien
import sapien.physx
import sapien.render
import torch
from gymnasium.vector.utils import batch_space
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs.actor import Actor
from mani_skill.utils.structs.pose import Pose
from mani_skill.utils.structs.types import SimConfig

from lgrl.explorllm.letters import (
    HELDOUT_LETTERS,
    LETTER_THICKNESS,
    STROKE_WIDTH,
    TRAIN_LETTERS,
    add_letter_to_builder,
    footprint_radius,
    points_on_letters,
    skeleton_table,
    stroke_table,
)
from lgrl.explorllm.tasks import LETTERS_TO_BOWLS, PLACE_LETTER_IN_BOWL
from lgrl.geometry import pose_compose, pose_inverse, quat_to_yaw, yaw_to_quat

#: RGB of every colour a letter or bowl can take.
COLORS: dict[str, tuple[float, float, float]] = {
    "red": (0.85, 0.10, 0.10),
    "green": (0.10, 0.65, 0.20),
    "blue": (0.15, 0.30, 0.90),
    "yellow": (0.95, 0.85, 0.10),
    "cyan": (0.10, 0.80, 0.85),
    # Held out:
    "orange": (1.00, 0.50, 0.00),
    "purple": (0.55, 0.15, 0.75),
    "pink": (1.00, 0.45, 0.70),
    "white": (0.95, 0.95, 0.95),
}
TRAIN_COLORS: tuple[str, ...] = ("red", "green", "blue", "yellow", "cyan")
HELDOUT_COLORS: tuple[str, ...] = ("orange", "purple", "pink", "white")
SPLITS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "train": (TRAIN_LETTERS, TRAIN_COLORS),
    "heldout": (HELDOUT_LETTERS, HELDOUT_COLORS),
}
LAYOUTS = ("NO", "AO")

PICK, PLACE = 0, 1
CAMERA = "top_camera"

# SAPIEN cylinders lie along their local x-axis; this rotation (90 deg about y) stands them up.
_X_TO_Z = sapien.Pose(q=[math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])
_TABLE_COLOR = (0.42, 0.36, 0.30)


class LetterTabletopEnv(BaseEnv):  # type: ignore[misc]  # BaseEnv is untyped
    """**Task Description:**
    Base of the ExploRLLM tabletop tasks: three letters and three coloured bowls on a table, seen by a
    top-down RGB-D camera, manipulated by a floating suction cup with one-step pick / place
    primitives (see the module docstring). Subclasses define the command and ``evaluate``.

    Frames: world z is up; the table top is z = 0; the workspace is the square |x|, |y| <= 0.28 m
    that the camera sees. A letter's frame is described in :mod:`lgrl.explorllm.letters`; a bowl's
    origin is the centre of its base, on the table.

    **Randomizations** (``_initialize_episode``, from ManiSkill's seeded torch RNG):
    - which letters (3 distinct of the split's letters), the bowls' colours (3 distinct of the split's
      colours) and the letters' colours (per task)
    - the letters' yaw, uniform in [-pi, pi)
    - positions: ``layout="NO"`` rejection-samples centres so no two objects' footprint circles
      overlap; ``layout="AO"`` puts each letter next to an earlier object so footprints overlap
      (letters may lie on each other; they only keep clear of the bowls' walls), then settles

    **Success Conditions:** per subclass, in ``evaluate``.
    """

    SUPPORTED_ROBOTS = ["none"]
    SUPPORTED_REWARD_MODES = ["sparse", "dense", "normalized_dense", "none"]

    num_letters: int = 3
    num_bowls: int = 3
    # Table and workspace (metres).
    table_half_size: float = 0.6
    workspace_half: float = 0.28
    # Bowls.
    bowl_inner_radius: float = 0.06
    bowl_wall_thickness: float = 0.006
    bowl_wall_height: float = 0.035
    bowl_base_thickness: float = 0.004
    bowl_wall_segments: int = 16
    # Letters.
    letter_density: float = 400.0
    letter_friction: float = 0.8
    # Suction cup and primitive heights (of the cup's tip above the table).
    cup_radius: float = 0.007  # half-width of the square cup
    cup_length: float = 0.02
    approach_height: float = 0.06
    carry_height: float = 0.12
    descent_step: float = 0.01  # < the contact offset (0.02), so no touch is ever stepped over
    release_gap: float = 0.001  # a placed letter is released this far above what it lands on
    settle_steps: int = 60  # at most, after a release (0.3 s at 200 Hz)
    layout_samples: int = 128  # candidate layouts drawn per env for rejection sampling
    ao_settle_steps: int = 50
    suction_stiffness: float = 1e4  # drive gains (acceleration mode) while a letter is held
    suction_damping: float = 200.0
    cup_home: tuple[float, float, float] = (0.5, 0.5, 0.3)  # out of the camera's view

    def __init__(
        self,
        *args: Any,
        split: str = "train",
        layout: str = "NO",
        camera_size: int = 128,
        robot_uids: str = "none",
        **kwargs: Any,
    ) -> None:
        if split not in SPLITS:
            raise ValueError(f"split must be one of {sorted(SPLITS)}, not {split!r}")
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, not {layout!r}")
        self.split = split
        self.layout = layout
        self.camera_size = camera_size
        self.letter_names, self.color_names = SPLITS[split]
        self.bowl_outer_radius = self.bowl_inner_radius + self.bowl_wall_thickness
        self._strokes, self._stroke_mask = stroke_table(self.letter_names)
        self._skeletons = skeleton_table(self.letter_names)
        self._letter_radius = torch.tensor([footprint_radius(n) for n in self.letter_names])
        self._palette = torch.tensor([COLORS[c] for c in self.color_names])
        kwargs.setdefault("obs_mode", "rgb+depth")
        super().__init__(*args, robot_uids=robot_uids, **kwargs)
        if self.gpu_sim_enabled:
            raise NotImplementedError(
                "the suction primitives need the CPU simulator (runtime drives, contact separations)"
            )
        # (k, x, y): k < 0.5 picks, k >= 0.5 places.
        lim = self.workspace_half + 0.02
        self.single_action_space = gym.spaces.Box(
            low=np.array([0.0, -lim, -lim], dtype=np.float32),
            high=np.array([1.0, lim, lim], dtype=np.float32),
        )
        self._orig_single_action_space = self.single_action_space
        self.action_space = batch_space(self.single_action_space, n=self.num_envs)

    # ------------------------------------------------------------------ configuration
    @property
    def _default_sim_config(self) -> SimConfig:
        # 200 Hz keeps a 1 cm thick letter from tunnelling while it falls into a bowl.
        return SimConfig(sim_freq=200, control_freq=20)

    @property
    def _default_sensor_configs(self) -> list[CameraConfig]:
        height = 1.0
        fov = 2 * math.atan((self.workspace_half + 0.02) / height)
        # Image right = world +x, image up = world +y (a map view).
        pose = sapien_utils.look_at(eye=[0.0, 0.0, height], target=[0.0, 0.0, 0.0], up=[0, 1, 0])
        size = self.camera_size
        return [CameraConfig(CAMERA, pose, size, size, fov, 0.5, 1.5)]

    @property
    def _default_human_render_camera_configs(self) -> CameraConfig:
        pose = sapien_utils.look_at(eye=[0.0, -0.55, 0.65], target=[0.0, 0.0, 0.0])
        return CameraConfig("render_camera", pose, 512, 512, 1.0, 0.01, 10)

    def _load_agent(self, options: dict[str, Any]) -> None:
        super()._load_agent(options)  # robot_uids="none": no agent

    # ------------------------------------------------------------------ scene
    def _load_scene(self, options: dict[str, Any]) -> None:
        self.table = self._build_table()
        friction = self.letter_friction
        self._letter_physx_material = sapien.physx.PhysxMaterial(
            static_friction=friction, dynamic_friction=friction, restitution=0.0
        )
        self.letters: list[Actor] = []
        self._letter_materials: list[list[list[Any]]] = []
        for name in self.letter_names:
            actor, materials = self._build_per_env(f"letter_{name}", self._letter_builder(name))
            self.letters.append(actor)
            self._letter_materials.append(materials)
        self.bowls: list[Actor] = []
        self._bowl_materials: list[list[list[Any]]] = []
        for b in range(self.num_bowls):
            actor, materials = self._build_per_env(
                f"bowl_{b}", self._bowl_builder, kinematic=True, n_materials=2
            )
            self.bowls.append(actor)
            self._bowl_materials.append(materials)
        self.cup = self._build_cup()
        anchor = self.scene.create_actor_builder()
        anchor.set_initial_pose(sapien.Pose(p=list(self.cup_home)))
        self.suction_anchor = anchor.build_kinematic(name="suction_anchor")
        self._index_bodies()
        self._create_drives()

    def _build_table(self) -> Actor:
        builder = self.scene.create_actor_builder()
        half = [self.table_half_size, self.table_half_size, 0.05]
        pose = sapien.Pose(p=[0.0, 0.0, -0.05])
        builder.add_box_collision(pose=pose, half_size=half)
        wood = sapien.render.RenderMaterial(base_color=[*_TABLE_COLOR, 1.0], roughness=0.9)
        builder.add_box_visual(pose=pose, half_size=half, material=wood)
        builder.set_initial_pose(sapien.Pose())
        return builder.build_static(name="table")

    def _build_per_env(
        self, name: str, add_shapes: Any, kinematic: bool = False, n_materials: int = 1
    ) -> tuple[Actor, list[list[Any]]]:
        """One actor per sub-scene, each with its own render materials so that colours can differ
        per env (a builder shares one material object across the sub-scenes it builds)."""
        actors, materials = [], []
        for i in range(self.num_envs):
            builder = self.scene.create_actor_builder()
            material = [
                sapien.render.RenderMaterial(base_color=[0.5, 0.5, 0.5, 1.0], roughness=0.8)
                for _ in range(n_materials)
            ]
            add_shapes(builder, material)
            builder.set_initial_pose(sapien.Pose(p=[0.0, -0.5, 0.1]))
            if self.num_envs > 1:
                builder.set_scene_idxs([i])
            suffix = f"-{i}" if self.num_envs > 1 else ""
            build = builder.build_kinematic if kinematic else builder.build
            actors.append(build(name=name + suffix))
            materials.append(material)
        actor = actors[0] if self.num_envs == 1 else Actor.merge(actors, name=name)
        return actor, materials

    def _letter_builder(self, name: str) -> Any:
        def add(builder: Any, materials: list[Any]) -> None:
            add_letter_to_builder(
                builder, name, materials[0], self._letter_physx_material, self.letter_density
            )

        return add

    def _bowl_builder(self, builder: Any, material: list[Any]) -> None:
        """Base disc (material[1], drawn darker) and a ring wall of boxes (material[0])."""
        base_half = self.bowl_base_thickness / 2
        base_pose = sapien.Pose(p=[0.0, 0.0, base_half]) * _X_TO_Z
        radius = self.bowl_outer_radius
        # The base collides as 8 crossed spokes (a 16-gon), not a cylinder: SAPIEN's cylinder is a
        # PhysX custom geometry, and letters landing on cylinders crashed the CPU simulator.
        spokes = 8
        spoke = [radius, radius * math.tan(math.pi / (2 * spokes)), base_half]
        for i in range(spokes):
            a = math.pi * i / spokes
            pose = sapien.Pose(p=[0.0, 0.0, base_half], q=[math.cos(a / 2), 0, 0, math.sin(a / 2)])
            builder.add_box_collision(pose=pose, half_size=spoke)
        builder.add_cylinder_visual(
            pose=base_pose, radius=radius, half_length=base_half, material=material[1]
        )
        n = self.bowl_wall_segments
        mid = self.bowl_inner_radius + self.bowl_wall_thickness / 2
        # Chord length that closes the ring at its outer edge.
        half_len = self.bowl_outer_radius * math.tan(math.pi / n)
        half = [self.bowl_wall_thickness / 2, half_len, self.bowl_wall_height / 2]
        for i in range(n):
            a = 2 * math.pi * i / n
            pose = sapien.Pose(
                p=[mid * math.cos(a), mid * math.sin(a), self.bowl_wall_height / 2],
                q=[math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)],
            )
            builder.add_box_collision(pose=pose, half_size=half)
            builder.add_box_visual(pose=pose, half_size=half, material=material[0])

    def _build_cup(self) -> Actor:
        """The suction cup: a short cylinder whose origin is its tip (bottom centre), plus a visual
        shaft above it."""
        builder = self.scene.create_actor_builder()
        grey = sapien.render.RenderMaterial(base_color=[0.2, 0.2, 0.2, 1.0])
        pose = sapien.Pose(p=[0.0, 0.0, self.cup_length / 2]) * _X_TO_Z
        half = self.cup_length / 2
        # A square cup of half-width cup_radius (a box, not a cylinder: see _bowl_builder).
        box = [self.cup_radius, self.cup_radius, half]
        builder.add_box_collision(pose=sapien.Pose(p=[0.0, 0.0, half]), half_size=box)
        builder.add_cylinder_visual(
            pose=pose, radius=self.cup_radius, half_length=half, material=grey
        )
        shaft = sapien.Pose(p=[0.0, 0.0, self.cup_length + 0.05])
        builder.add_box_visual(pose=shaft, half_size=[0.004, 0.004, 0.05], material=grey)
        builder.set_initial_pose(sapien.Pose(p=list(self.cup_home)))
        return builder.build_kinematic(name="suction_cup")

    def _index_bodies(self) -> None:
        """Entity names -> (env, letter) so that contact reports can be read without lookups."""
        self._letter_of_entity: dict[str, tuple[int, int]] = {}
        for k, actor in enumerate(self.letters):
            for i, entity in enumerate(actor._objs):
                self._letter_of_entity[entity.name] = (i, k)
        self._cup_env_of_entity = {e.name: i for i, e in enumerate(self.cup._objs)}

    # ------------------------------------------------------------------ episodes
    def _initialize_episode(self, env_idx: torch.Tensor, options: dict[str, Any]) -> None:
        n_envs, n_l, n_b = self.num_envs, self.num_letters, self.num_bowls
        if not hasattr(self, "letter_ids"):
            self.letter_ids = torch.zeros((n_envs, n_l), dtype=torch.long)
            self.letter_colors = torch.zeros((n_envs, n_l), dtype=torch.long)
            self.bowl_colors = torch.zeros((n_envs, n_b), dtype=torch.long)
            self.target_letter = torch.zeros(n_envs, dtype=torch.long)
            self.target_bowl = torch.zeros(n_envs, dtype=torch.long)
            self.letter_to_bowl = torch.zeros((n_envs, n_l), dtype=torch.long)
            self.held = torch.full((n_envs,), -1, dtype=torch.long)
            self.low_level_errors = torch.zeros(n_envs, dtype=torch.long)
            self.last_pick_failed = torch.zeros(n_envs, dtype=torch.bool)
            self.last_invalid = torch.zeros(n_envs, dtype=torch.bool)
            self.last_progress = torch.zeros(n_envs, dtype=torch.long)
            self.last_tip_height = torch.full((n_envs,), math.nan)
        idx = env_idx.cpu()
        b = len(idx)
        for i in idx.tolist():
            self._release(i)
        self.held[idx] = -1
        self.low_level_errors[idx] = 0
        self.last_pick_failed[idx] = False
        self.last_invalid[idx] = False
        self.last_progress[idx] = 0

        self.letter_ids[idx] = torch.rand(b, len(self.letter_names)).argsort(dim=1)[:, :n_l]
        self.bowl_colors[idx] = torch.rand(b, len(self.color_names)).argsort(dim=1)[:, :n_b]
        self._sample_command(idx)

        self._apply_colors(idx)
        todo = idx
        for _ in range(3):
            xy, yaw = self._sample_layout(self.letter_ids[todo])
            self._place_objects(todo, xy, yaw)
            if self.layout != "AO":
                break
            # AO: let stacked letters come to rest; redraw any env where one slid into a bowl.
            self._settle(self.ao_settle_steps)
            slid = (self.letter_in_bowl()[todo] >= 0).any(dim=1)
            todo = todo[slid]
            if len(todo) == 0:
                break

    def _sample_command(self, idx: torch.Tensor) -> None:
        """Letter colours and the command; per task."""
        raise NotImplementedError

    def _sample_layout(self, letter_ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Bowl then letter centres (B, n_b + n_l, 2) and letter yaws (B, n_l), by rejection
        sampling ``layout_samples`` candidates per env and keeping the first that is valid (or the
        least invalid, which in practice never happens at this density)."""
        b, k, n_b, n_l = letter_ids.shape[0], self.layout_samples, self.num_bowls, self.num_letters
        radii = torch.cat(
            [torch.full((b, n_b), self.bowl_outer_radius), self._letter_radius[letter_ids]], dim=1
        )  # (B, n)
        yaw = (torch.rand(b, k, n_l) * 2 - 1) * math.pi
        half = self.workspace_half - radii[:, None, :]  # (B, 1, n)
        xy = (torch.rand(b, k, n_b + n_l, 2) * 2 - 1) * half[..., None]
        bad = self._layout_violations(xy, yaw, radii, letter_ids, "NO")  # (B, K)
        if self.layout == "AO":
            # Where no AO candidate is valid, the NO candidates (valid AO layouts too) stand in.
            ao_xy = self._ao_letter_positions(xy, radii, half)
            ao_bad = self._layout_violations(ao_xy, yaw, radii, letter_ids, "AO")
            use_ao = (ao_bad.amin(dim=1) == 0)[:, None]
            xy = torch.where(use_ao[..., None, None], ao_xy, xy)
            bad = torch.where(use_ao, ao_bad, bad)
        best = bad.argmin(dim=1)  # the first valid candidate if there is one
        rows = torch.arange(b)
        return xy[rows, best], yaw[rows, best]

    def _ao_letter_positions(
        self, xy: torch.Tensor, radii: torch.Tensor, half: torch.Tensor
    ) -> torch.Tensor:
        """Move each letter next to a random earlier object (a bowl or an earlier letter) so their
        footprint circles overlap: a letter's circle may reach into a bowl's by up to half its own
        radius (the wall check then keeps its strokes off the bowl); letters may overlap deeply."""
        b, k, n_b = xy.shape[0], xy.shape[1], self.num_bowls
        xy = xy.clone()
        for j in range(n_b, xy.shape[2]):
            anchor = (torch.rand(b, k) * j).long()
            anchor_xy = torch.gather(xy, 2, anchor[..., None, None].expand(b, k, 1, 2))[:, :, 0]
            anchor_r = torch.gather(radii[:, None, :].expand(b, k, -1), 2, anchor[..., None])[
                ..., 0
            ]
            r = radii[:, None, j]
            u = torch.rand(b, k)
            near_bowl = anchor_r + STROKE_WIDTH + r * (0.5 + 0.5 * u)
            reach = torch.where(anchor < n_b, near_bowl, (anchor_r + r) * (0.3 + 0.7 * u))
            angle = torch.rand(b, k) * 2 * math.pi
            offset = torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1) * reach[..., None]
            lim = half[:, :, j, None]
            xy[:, :, j] = torch.maximum(torch.minimum(anchor_xy + offset, lim), -lim)
        return xy

    def _layout_violations(
        self,
        xy: torch.Tensor,
        yaw: torch.Tensor,
        radii: torch.Tensor,
        letter_ids: torch.Tensor,
        layout: str,
    ) -> torch.Tensor:
        """Count of broken placement rules per candidate layout (B, K)."""
        n_b = self.num_bowls
        margin = 0.005
        dist = (xy[:, :, :, None, :] - xy[:, :, None, :, :]).norm(dim=-1)  # (B, K, n, n)
        need = radii[:, None, :, None] + radii[:, None, None, :] + margin
        n = xy.shape[2]
        upper = torch.triu(torch.ones(n, n, dtype=torch.bool), diagonal=1)
        if layout == "NO":
            clash: torch.Tensor = ((dist < need) & upper).flatten(2).sum(-1)
            return clash
        # AO: bowls stay clear of each other, and no letter's strokes may touch a bowl's wall.
        bowl_clash: torch.Tensor = ((dist < need) & upper)[:, :, :n_b, :n_b].flatten(2).sum(-1)
        return bowl_clash + self._letters_touch_walls(xy, yaw, letter_ids)

    def _letters_touch_walls(
        self, xy: torch.Tensor, yaw: torch.Tensor, letter_ids: torch.Tensor
    ) -> torch.Tensor:
        """Number of (letter, bowl) pairs (B, K) where some stroke of the letter comes within 4 mm
        of the bowl's footprint (its skeleton within that plus half a stroke width)."""
        n_b = self.num_bowls
        skel = self._skeletons[letter_ids]  # (B, n_l, P, 2) in letter frames
        c, s = torch.cos(yaw)[..., None], torch.sin(yaw)[..., None]  # (B, K, n_l, 1)
        sx, sy = skel[:, None, ..., 0], skel[:, None, ..., 1]  # (B, 1, n_l, P)
        world = torch.stack([c * sx - s * sy, s * sx + c * sy], dim=-1) + xy[:, :, n_b:, None, :]
        bowls = xy[:, :, :n_b]  # (B, K, n_b, 2)
        d = (world[:, :, :, None] - bowls[:, :, None, :, None, :]).norm(dim=-1)  # (B,K,n_l,n_b,P)
        reach = self.bowl_outer_radius + STROKE_WIDTH / 2 + 0.004
        count: torch.Tensor = (d.amin(dim=-1) < reach).flatten(2).sum(-1)
        return count

    def _place_objects(self, idx: torch.Tensor, xy: torch.Tensor, yaw: torch.Tensor) -> None:
        b, n_b, n_l = len(idx), self.num_bowls, self.num_letters
        for j, bowl in enumerate(self.bowls):
            p = torch.zeros(b, 3)
            p[:, :2] = xy[:, j]
            self._set_pose(bowl, idx, p, torch.tensor([1.0, 0.0, 0.0, 0.0]).expand(b, 4))
        # Every letter starts parked off-camera at the table's edge; the episode's three move in.
        for k, letter in enumerate(self.letters):
            park = torch.tensor([-0.5 + 0.1 * k, -0.5, LETTER_THICKNESS / 2]).expand(b, 3)
            self._set_pose(letter, idx, park.clone(), torch.tensor([1.0, 0, 0, 0]).expand(b, 4))
        for j in range(n_l):
            ids = self.letter_ids[idx, j]
            p = torch.zeros(b, 3)
            p[:, :2] = xy[:, n_b + j]
            # AO: later letters start higher, so overlapping ones come to rest on earlier ones.
            gap = (LETTER_THICKNESS + 0.003) * j if self.layout == "AO" else 0.0
            p[:, 2] = LETTER_THICKNESS / 2 + gap
            q = yaw_to_quat(yaw[:, j])
            for k in torch.unique(ids).tolist():
                sel = ids == k
                self._set_pose(self.letters[k], idx[sel], p[sel], q[sel])
        self._set_cup(idx, torch.tensor(self.cup_home).expand(b, 3).clone())

    def _set_pose(
        self, actor: Actor, idx: torch.Tensor, p: torch.Tensor, q: torch.Tensor | None
    ) -> None:
        """Set ``actor``'s pose in the envs ``idx`` (others untouched) and zero its velocity."""
        if len(idx) == 0:
            return
        raw = actor.pose.raw_pose.clone()
        raw[idx, :3] = p
        if q is not None:
            raw[idx, 3:] = q
        actor.set_pose(Pose.create(raw))
        if actor.px_body_type == "dynamic":
            lin, ang = actor.linear_velocity.clone(), actor.angular_velocity.clone()
            lin[idx] = 0.0
            ang[idx] = 0.0
            actor.set_linear_velocity(lin)
            actor.set_angular_velocity(ang)

    def _set_cup(self, idx: torch.Tensor, tip: torch.Tensor) -> None:
        """Move the cup and the suction anchor that rides with it (tip positions, envs ``idx``)."""
        self._set_pose(self.cup, idx, tip, None)
        self._set_pose(self.suction_anchor, idx, tip, None)

    def _apply_colors(self, idx: torch.Tensor) -> None:
        for i in idx.tolist():
            for j in range(self.num_bowls):
                rgb = self._palette[self.bowl_colors[i, j]]
                wall, base = self._bowl_materials[j][i]
                wall.base_color = [*rgb.tolist(), 1.0]
                base.base_color = [*(0.7 * rgb).tolist(), 1.0]
            for j in range(self.num_letters):
                color = self._palette[self.letter_colors[i, j]].tolist()
                self._letter_materials[int(self.letter_ids[i, j])][i][0].base_color = [*color, 1.0]

    # ------------------------------------------------------------------ state accessors
    def letter_poses(self) -> torch.Tensor:
        """(N, n_l, 7) world poses (p, wxyz) of the episode's letters, in slot order."""
        poses = torch.stack([a.pose.raw_pose for a in self.letters], dim=1)  # (N, L_all, 7)
        return torch.gather(poses, 1, self.letter_ids[..., None].expand(-1, -1, 7))

    def letter_states(self) -> torch.Tensor:
        """(N, n_l, 3): each letter's x, y and yaw (heading of its frame's x-axis)."""
        poses = self.letter_poses()
        return torch.cat([poses[..., :2], quat_to_yaw(poses[..., 3:])[..., None]], dim=-1)

    def bowl_positions(self) -> torch.Tensor:
        """(N, n_b, 3) world positions of the bowls' base centres."""
        return torch.stack([b.pose.p for b in self.bowls], dim=1)

    def letter_rgb(self) -> torch.Tensor:
        """(N, n_l, 3) colours of the letters."""
        return self._palette[self.letter_colors]

    def bowl_rgb(self) -> torch.Tensor:
        """(N, n_b, 3) colours of the bowls."""
        return self._palette[self.bowl_colors]

    def letter_name(self, env: int, slot: int) -> str:
        return self.letter_names[int(self.letter_ids[env, slot])]

    def color_name(self, palette_index: int | torch.Tensor) -> str:
        return self.color_names[int(palette_index)]

    def cup_position(self) -> torch.Tensor:
        """(N, 3) world position of the suction cup's tip."""
        p: torch.Tensor = self.cup.pose.p
        return p

    def letter_in_bowl(self) -> torch.Tensor:
        """(N, n_l) index of the bowl each letter rests in, or -1: its centre lies within the bowl's
        inner radius, below the wall's top, and it is not held."""
        letters = self.letter_poses()[..., :3]
        bowls = self.bowl_positions()
        d = (letters[:, :, None, :2] - bowls[:, None, :, :2]).norm(dim=-1)  # (N, n_l, n_b)
        low = letters[..., 2:3] < self.bowl_wall_height
        inside = (d < self.bowl_inner_radius) & low
        slots = torch.arange(self.num_letters)
        inside &= (slots[None, :] != self.held[:, None])[..., None]
        first = inside.float().argmax(dim=-1)
        return torch.where(inside.any(dim=-1), first, torch.full_like(first, -1))

    def instruction(self, env: int = 0) -> str:
        raise NotImplementedError

    # ------------------------------------------------------------------ camera
    def camera_matrices(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The top-down camera's OpenCV intrinsics (N, 3, 3) and world->camera extrinsics
        (N, 3, 4), read from the sensor (not assumed)."""
        params = self._sensors[CAMERA].get_params()
        return params["intrinsic_cv"].float().cpu(), params["extrinsic_cv"].float().cpu()

    def world_to_pixel(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """World points (N, P, 3) -> pixel coordinates (N, P, 2) as (u = column, v = row), whose
        pixel index is the floor, and their depth along the optical axis (N, P) in metres."""
        k, ext = self.camera_matrices()
        cam = points @ ext[:, :, :3].transpose(1, 2) + ext[:, None, :, 3]
        uvw = cam @ k.transpose(1, 2)
        return uvw[..., :2] / uvw[..., 2:3], cam[..., 2]

    def pixel_to_world(self, uv: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """Pixels (N, P, 2) with depth along the optical axis (N, P) metres -> world (N, P, 3)."""
        k, ext = self.camera_matrices()
        ones = torch.ones_like(uv[..., :1])
        rays = torch.cat([uv, ones], dim=-1) @ torch.linalg.inv(k).transpose(1, 2)
        cam = rays * depth[..., None]
        rot, t = ext[:, :, :3], ext[:, :, 3]
        world: torch.Tensor = (cam - t[:, None, :]) @ rot  # R^T (x - t), row-vector form
        return world

    def xy_to_pixel(self, xy: torch.Tensor, z: float = 0.0) -> torch.Tensor:
        """World xy (N, P, 2) at height z -> pixel coordinates (N, P, 2) (u = column, v = row)."""
        points = torch.cat([xy, torch.full_like(xy[..., :1], z)], dim=-1)
        return self.world_to_pixel(points)[0]

    def pixel_to_xy(self, uv: torch.Tensor, z: float = 0.0) -> torch.Tensor:
        """Pixel coordinates (N, P, 2) -> world xy (N, P, 2) where their rays meet the plane z."""
        near = self.pixel_to_world(uv, torch.ones_like(uv[..., 0]))
        origin = self.pixel_to_world(uv, torch.zeros_like(uv[..., 0]))  # the camera centre
        s = (z - origin[..., 2]) / (near[..., 2] - origin[..., 2])
        return (origin + s[..., None] * (near - origin))[..., :2]

    # ------------------------------------------------------------------ primitives
    def execute(
        self, primitive: int | torch.Tensor, xy: torch.Tensor, env_mask: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        """Run one pick (0) or place (1) primitive per env at world ``xy`` (N, 2) (or (2,)).

        ``primitive`` is an int or an (N,) tensor; ``env_mask`` (N,) limits which envs act. Returns
        (N,) tensors: ``picked`` (a letter was attached), ``placed`` (a held letter was released),
        ``pick_failed`` (a pick that attached nothing: a low-level error), ``invalid`` (pick while
        holding, or place with nothing held: nothing happens), ``slot`` (letter picked or placed,
        -1 if none) and ``tip_height`` (where the cup's tip stopped descending: on a letter, or 0 on
        the table; for a place, where the letter was released; NaN where nothing ran).
        """
        n = self.num_envs
        xy = torch.as_tensor(xy, dtype=torch.float32).cpu().reshape(-1, 2).expand(n, 2)
        k = torch.as_tensor(primitive).cpu().reshape(-1).expand(n).round().long()
        mask = torch.ones(n, dtype=torch.bool) if env_mask is None else env_mask.cpu().bool()
        slot = self.held.clone()
        self.last_tip_height = torch.full((n,), math.nan)
        placed_before = self.letters_placed()
        picked, pick_failed, invalid_pick = self._pick(xy, mask & (k == PICK))
        placed, invalid_place = self._place(xy, mask & (k != PICK))
        self.last_progress = self.letters_placed() - placed_before
        slot = torch.where(picked, self.held, torch.where(placed, slot, torch.full_like(slot, -1)))
        self.last_pick_failed = pick_failed
        self.last_invalid = invalid_pick | invalid_place
        self.low_level_errors += pick_failed.long()
        return {
            "picked": picked,
            "placed": placed,
            "pick_failed": pick_failed,
            "invalid": self.last_invalid.clone(),
            "slot": slot,
            "tip_height": self.last_tip_height.clone(),
        }

    def _wake_letters(self) -> None:
        # A moved kinematic body does not wake sleeping bodies, and sleeping pairs report no contacts.
        for actor in self.letters:
            for body in actor._bodies:
                body.wake_up()

    def _cup_contacts(
        self, moving: torch.Tensor, held_body: bool
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per env, the smallest separation (inf if none) of a roughly vertical contact of the cup
        with a letter (``held_body=False``), or of the held letter with anything but the cup; and
        the letter touched (-1 when none, or not a letter)."""
        n = self.num_envs
        sep = torch.full((n,), math.inf)
        touched = torch.full((n,), -1, dtype=torch.long)
        held_names: dict[str, int] = {}
        if held_body:
            for i in torch.nonzero(moving).flatten().tolist():
                k = int(self.letter_ids[i, self.held[i]])
                held_names[self.letters[k]._objs[i].name] = i
        for contact in self.scene.px.get_contacts():
            names = (contact.bodies[0].entity.name, contact.bodies[1].entity.name)
            for a, other in ((0, 1), (1, 0)):
                env = (held_names if held_body else self._cup_env_of_entity).get(names[a])
                if env is None or not bool(moving[env]):
                    continue
                if held_body and names[other] in self._cup_env_of_entity:
                    continue
                hit = self._letter_of_entity.get(names[other])
                if not held_body and hit is None:
                    continue
                for point in contact.points:
                    if abs(float(point.normal[2])) > 0.5 and point.separation < sep[env]:
                        sep[env] = float(point.separation)
                        touched[env] = -1 if hit is None else hit[1]
        return sep, touched

    def _pick(self, xy: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, ...]:
        n = self.num_envs
        invalid = mask & (self.held >= 0)
        active = mask & ~invalid
        picked = torch.zeros(n, dtype=torch.bool)
        if not bool(active.any()):
            return picked, torch.zeros(n, dtype=torch.bool), invalid
        self._wake_letters()
        tip = torch.zeros(n, 3)
        tip[:, :2] = xy
        tip[:, 2] = self.approach_height
        moving = active.clone()
        touched = torch.full((n,), -1, dtype=torch.long)
        while bool(moving.any()):
            self._set_cup(torch.nonzero(moving).flatten(), tip[moving])
            self.scene.step()
            sep, hit = self._cup_contacts(moving, held_body=False)
            reach = moving & (sep <= self.descent_step)
            tip[reach, 2] -= sep[reach].clamp(min=0.0)
            touched[reach] = hit[reach]
            moving &= ~reach
            tip[moving, 2] -= self.descent_step
            floor = moving & (tip[:, 2] <= 0.0)
            tip[floor, 2] = 0.0
            moving &= ~floor
        self.last_tip_height[active] = tip[active, 2]
        for i in torch.nonzero(active).flatten().tolist():
            k = int(touched[i])
            slots = torch.nonzero(self.letter_ids[i] == k).flatten()
            if k < 0 or len(slots) == 0:
                continue
            self._set_cup(torch.tensor([i]), tip[i : i + 1])
            self._attach(i, k)
            self.held[i] = int(slots[0])
            picked[i] = True
        lift = torch.nonzero(picked).flatten()
        tip[:, 2] = self.carry_height
        self._move_cup_with_letter(lift, tip[lift])
        home = torch.nonzero(active & ~picked).flatten()
        self._set_cup(home, torch.tensor(self.cup_home).expand(len(home), 3))
        return picked, active & ~picked, invalid

    def _create_drives(self) -> None:
        """One drive per (env, letter) from the suction anchor to the letter, created slack
        (zero stiffness: it exerts nothing); suction engages one by stiffening it at run time.

        The anchor rides with the cup and has no collision shapes: PhysX turns off collisions
        between a joint's two bodies, and the cup must keep touching the letters. (A drive created
        at each pick and removed at release would also do; it was set aside while chasing a crash
        that turned out to come from SAPIEN's cylinder collision shapes, now replaced by boxes.)
        """
        self._drives: list[list[Any]] = []
        for i in range(self.num_envs):
            anchor = self.suction_anchor._objs[i]
            row = []
            for letter in self.letters:
                body = letter._objs[i]
                drive = self.scene.sub_scenes[i].create_drive(
                    anchor, sapien.Pose(), body, sapien.Pose()
                )
                row.append(drive)
            self._drives.append(row)
        self._attached: list[int | None] = [None] * self.num_envs

    def _attach(self, env: int, letter: int) -> None:
        """Suction on: hold the letter at its current pose relative to the cup with a stiff drive
        (acceleration mode, so the same gains hold any letter)."""
        anchor, body = self.suction_anchor._objs[env], self.letters[letter]._objs[env]
        drive = self._drives[env][letter]
        drive.set_drive_target(anchor.pose.inv() * body.pose)
        for axis in ("x", "y", "z"):
            getattr(drive, f"set_drive_property_{axis}")(
                self.suction_stiffness, self.suction_damping, mode="acceleration"
            )
        drive.set_drive_property_slerp(
            self.suction_stiffness, self.suction_damping, mode="acceleration"
        )
        self._attached[env] = letter

    def _release(self, env: int) -> None:
        """Suction off: make the active drive slack again, if any."""
        letter = self._attached[env]
        if letter is not None:
            drive = self._drives[env][letter]
            for axis in ("x", "y", "z"):
                getattr(drive, f"set_drive_property_{axis}")(0.0, 0.0, mode="acceleration")
            drive.set_drive_property_slerp(0.0, 0.0, mode="acceleration")
            self._attached[env] = None

    def _held_in_cup(self, envs: torch.Tensor) -> torch.Tensor:
        """(len(envs), 7) pose of each held letter in its cup's frame."""
        rows = []
        for i in envs.tolist():
            k = int(self.letter_ids[i, self.held[i]])
            cup = self.cup.pose.raw_pose[i : i + 1]
            rows.append(pose_compose(pose_inverse(cup), self.letters[k].pose.raw_pose[i : i + 1]))
        return torch.cat(rows) if rows else torch.zeros(0, 7)

    def _move_cup_with_letter(self, envs: torch.Tensor, tip: torch.Tensor) -> None:
        """Teleport cups (and the letters they hold, rigidly) in ``envs`` to tip positions."""
        if len(envs) == 0:
            return
        in_cup = self._held_in_cup(envs)
        self._set_cup(envs, tip)
        cup = self.cup.pose.raw_pose[envs]
        letter = pose_compose(cup, in_cup)
        for row, i in enumerate(envs.tolist()):
            k = int(self.letter_ids[i, self.held[i]])
            sel = torch.tensor([i])
            self._set_pose(
                self.letters[k], sel, letter[row : row + 1, :3], letter[row : row + 1, 3:]
            )

    def _place(self, xy: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        n = self.num_envs
        invalid = mask & (self.held < 0)
        active = mask & ~invalid
        if not bool(active.any()):
            return torch.zeros(n, dtype=torch.bool), invalid
        envs = torch.nonzero(active).flatten()
        self._wake_letters()
        # Lowest point of the held letter below the cup's tip (it hangs flat from the cup).
        drop = torch.zeros(n)
        drop[envs] = -self._held_in_cup(envs)[:, 2] + LETTER_THICKNESS / 2
        tip = torch.zeros(n, 3)
        tip[:, :2] = xy
        tip[:, 2] = self.approach_height + drop
        moving = active.clone()
        while bool(moving.any()):
            self._move_cup_with_letter(torch.nonzero(moving).flatten(), tip[moving])
            self.scene.step()
            sep, _ = self._cup_contacts(moving, held_body=True)
            reach = moving & (sep <= self.descent_step)
            tip[reach, 2] -= (sep[reach] - self.release_gap).clamp(min=0.0)
            moving &= ~reach
            tip[moving, 2] -= self.descent_step
            floor = moving & (tip[:, 2] - drop <= self.release_gap)
            tip[floor, 2] = drop[floor] + self.release_gap
            moving &= ~floor
        self._move_cup_with_letter(envs, tip[envs])
        self.last_tip_height[envs] = tip[envs, 2]
        for i in envs.tolist():
            self._release(i)
        self.held[envs] = -1
        self._set_cup(envs, torch.tensor(self.cup_home).expand(len(envs), 3))
        self._settle()
        return active, invalid

    def _settle(self, most: int | None = None) -> None:
        """Step physics until the letters rest (checked every 5 steps) or ``most`` steps
        (default ``settle_steps``) pass."""
        for step in range(self.settle_steps if most is None else most):
            self.scene.step()
            if step % 5 == 4:
                speed = torch.stack([a.linear_velocity.norm(dim=-1) for a in self.letters])
                spin = torch.stack([a.angular_velocity.norm(dim=-1) for a in self.letters])
                if float(speed.max()) < 0.01 and float(spin.max()) < 0.1:
                    break

    # ------------------------------------------------------------------ gym plumbing
    def _step_action(self, action: Any) -> torch.Tensor | None:
        """One RL step = one primitive: ``action`` is (k, x, y) per env, see the module docstring."""
        if action is None:  # BaseEnv's "step without action": nothing moves
            return None
        a = torch.as_tensor(action, dtype=torch.float32).cpu().reshape(-1, 3)
        a = a.expand(self.num_envs, 3)
        self.execute((a[:, 0] >= 0.5).long(), a[:, 1:])
        return a

    def _get_obs_agent(self) -> dict[str, torch.Tensor]:
        """The gripper's state: whether the cup holds a letter, and where its tip is."""
        return {"holding": (self.held >= 0).float()[:, None], "cup_pos": self.cup_position()}

    def _get_obs_extra(self, info: dict[str, Any]) -> dict[str, torch.Tensor]:
        """Ground truth for the ExploRLLM observation layer (which adds detection noise and crops)."""
        return {
            "letter_states": self.letter_states().flatten(1),
            "bowl_xy": self.bowl_positions()[..., :2].flatten(1),
            "letter_ids": self.letter_ids.float(),
            "letter_colors": self.letter_colors.float(),
            "bowl_colors": self.bowl_colors.float(),
            "held": self.held.float()[:, None],
            "command": self.command().float(),
        }

    def command(self) -> torch.Tensor:
        """The interpreted command as integers (N, c); per task."""
        raise NotImplementedError

    def get_state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = self.scene.get_sim_state()  # no agent, so no controller state
        return state

    #: Reward for each letter the step brought into the bowl the command wants it in (taking one
    #: out costs as much), divided by the number of letters; 0 where the command has one move, so
    #: that its success is the only progress.
    progress_reward = 0.0

    def letters_placed(self, in_bowl: torch.Tensor | None = None) -> torch.Tensor:
        """(N,) how many letters rest in the bowl the command wants them in; per task.
        ``in_bowl`` is :meth:`letter_in_bowl` when the caller has it already."""
        raise NotImplementedError

    def compute_dense_reward(
        self, obs: Any, action: torch.Tensor, info: dict[str, Any]
    ) -> torch.Tensor:
        """The paper's sparse plus dense reward: +1 on success; ``progress_reward`` shared over the
        letters for each one the step put where the command wants it (a difference of potentials,
        so putting a letter back and forth earns nothing); -0.1 for a failed suction, -0.05 for an
        invalid primitive."""
        success: torch.Tensor = info["success"].float()
        failed: torch.Tensor = info["last_pick_failed"].float()
        invalid: torch.Tensor = info["last_invalid"].float()
        progress: torch.Tensor = info["last_progress"].float() * self.progress_reward
        progress = progress / self.num_letters
        return success + progress - 0.1 * failed - 0.05 * invalid

    def compute_normalized_dense_reward(
        self, obs: Any, action: torch.Tensor, info: dict[str, Any]
    ) -> torch.Tensor:
        """Not normalised: the paper's reward as it is (at most 1 + ``progress_reward`` on a step,
        which the paper's SAC trains on unscaled); ManiSkill's ``normalized_dense`` mode asks
        for this method, so it names the same reward as ``dense``."""
        return self.compute_dense_reward(obs=obs, action=action, info=info)

    def _common_info(self, in_bowl: torch.Tensor) -> dict[str, torch.Tensor]:
        return {
            "letter_in_bowl": in_bowl,
            "held": self.held.clone(),
            "low_level_errors": self.low_level_errors.clone(),
            "last_pick_failed": self.last_pick_failed.clone(),
            "last_invalid": self.last_invalid.clone(),
            "last_progress": self.last_progress.clone(),
        }


@register_env(PLACE_LETTER_IN_BOWL.task_id, max_episode_steps=PLACE_LETTER_IN_BOWL.episode_steps)
class PlaceLetterInBowlEnv(LetterTabletopEnv):
    """**Task Description:**
    "Pick the [letter] and place it in the [color] bowl" (ExploRLLM's short-horizon task): three
    distinct letters and three bowls of distinct colours; the command names one letter and one bowl.

    **Randomizations:** as :class:`LetterTabletopEnv`; each letter's colour is uniform over the
    split's colours (so colour does not identify the letter); the target letter and bowl are uniform.

    **Success Conditions:**
    - the target letter rests in the target bowl (``letter_in_bowl``) and is not held
    """

    def _sample_command(self, idx: torch.Tensor) -> None:
        b = len(idx)
        self.letter_colors[idx] = torch.randint(len(self.color_names), (b, self.num_letters))
        self.target_letter[idx] = torch.randint(self.num_letters, (b,))
        self.target_bowl[idx] = torch.randint(self.num_bowls, (b,))

    def command(self) -> torch.Tensor:
        """(N, 2): target letter slot, target bowl slot."""
        return torch.stack([self.target_letter, self.target_bowl], dim=1)

    def instruction(self, env: int = 0) -> str:
        letter = self.letter_name(env, int(self.target_letter[env]))
        color = self.color_name(self.bowl_colors[env, self.target_bowl[env]])
        return f"Pick the {letter} and place it in the {color} bowl"

    def letters_placed(self, in_bowl: torch.Tensor | None = None) -> torch.Tensor:
        in_bowl = self.letter_in_bowl() if in_bowl is None else in_bowl
        rows = torch.arange(self.num_envs)
        return (in_bowl[rows, self.target_letter] == self.target_bowl).long()

    def evaluate(self) -> dict[str, torch.Tensor]:
        in_bowl = self.letter_in_bowl()
        return {"success": self.letters_placed(in_bowl) == 1, **self._common_info(in_bowl)}


@register_env(LETTERS_TO_BOWLS.task_id, max_episode_steps=LETTERS_TO_BOWLS.episode_steps)
class LettersToBowlsEnv(LetterTabletopEnv):
    """**Task Description:**
    "Put all letters in the bowl of the corresponding color" (ExploRLLM's long-horizon task): three
    letters, each coloured like one of the three bowls (a one-to-one match).

    **Randomizations:** as :class:`LetterTabletopEnv`; the letter-to-bowl matching is a uniform
    permutation.

    **Success Conditions:**
    - every letter rests in the bowl of its colour and none is held
    """

    def _sample_command(self, idx: torch.Tensor) -> None:
        perm = torch.rand(len(idx), self.num_bowls).argsort(dim=1)[:, : self.num_letters]
        self.letter_to_bowl[idx] = perm
        self.letter_colors[idx] = torch.gather(self.bowl_colors[idx], 1, perm)

    def command(self) -> torch.Tensor:
        """(N, n_l): the bowl slot each letter belongs in."""
        return self.letter_to_bowl.clone()

    def instruction(self, env: int = 0) -> str:
        return LETTERS_TO_BOWLS.instruction

    progress_reward = 1.0

    def letters_placed(self, in_bowl: torch.Tensor | None = None) -> torch.Tensor:
        in_bowl = self.letter_in_bowl() if in_bowl is None else in_bowl
        return (in_bowl == self.letter_to_bowl).sum(dim=1)

    def evaluate(self) -> dict[str, torch.Tensor]:
        in_bowl = self.letter_in_bowl()
        correct = self.letters_placed(in_bowl)
        return {
            "success": correct == self.num_letters,
            "num_correct": correct,
            **self._common_info(in_bowl),
        }


def grasp_points(env: LetterTabletopEnv, slots: torch.Tensor, grid: int = 33) -> torch.Tensor:
    """(N, 2) world xy of the point of each env's letter ``slots`` (N,) that lies on its solid
    footprint (2 mm inside an edge) nearest its centre: the rim of an O, never its hole."""
    n = env.num_envs
    rows = torch.arange(n)
    ids = env.letter_ids[rows, slots]
    axis = torch.linspace(-0.04, 0.04, grid)
    local = torch.stack(torch.meshgrid(axis, axis, indexing="xy"), dim=-1).reshape(1, -1, 2)
    local = local.expand(n, -1, -1)
    solid = points_on_letters(local, env._strokes[ids], env._stroke_mask[ids], margin=-0.002)
    dist = torch.where(
        solid, local.norm(dim=-1), torch.full_like(solid, math.inf, dtype=torch.float)
    )
    best = local[rows, dist.argmin(dim=1)]  # (N, 2) in the letter frames
    state = env.letter_states()[rows, slots]  # (N, 3)
    c, s = torch.cos(state[:, 2]), torch.sin(state[:, 2])
    rotated = torch.stack(
        [c * best[:, 0] - s * best[:, 1], s * best[:, 0] + c * best[:, 1]], dim=-1
    )
    return state[:, :2] + rotated


def oracle_action(env: LetterTabletopEnv) -> torch.Tensor:
    """A scripted expert from ground truth: (N, 3) actions (k, x, y).

    Not holding: pick the letter to move (the target letter; for LettersToBowls the first letter
    not yet in its bowl) at :func:`grasp_points`. Holding: place it so that its centre lands on its
    bowl's centre (the cup's offset from the letter's centre is kept from the pick).
    """
    n = env.num_envs
    rows = torch.arange(n)
    command = env.command()
    if isinstance(env, PlaceLetterInBowlEnv):
        slot, bowl = command[:, 0], command[:, 1]
    else:
        wrong = env.letter_in_bowl() != command
        slot = torch.where(env.held >= 0, env.held, wrong.float().argmax(dim=1))
        bowl = command[rows, slot]
    holding = env.held >= 0
    slot = torch.where(holding, env.held, slot)
    pick_xy = grasp_points(env, slot)
    offset = env.cup_position()[:, :2] - env.letter_states()[rows, slot, :2]
    place_xy = env.bowl_positions()[rows, bowl, :2] + offset
    xy = torch.where(holding[:, None], place_xy, pick_xy)
    return torch.cat([holding.float()[:, None], xy], dim=1)
