"""The tabletop env both ExploRLLM tasks share: configuration, episode initialisation, state
accessors, the camera and the reward. The scene is built by :mod:`.scene`, the primitives run by
:mod:`.suction`, the start layout drawn by :mod:`.layout_sampling`."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector.utils import batch_space
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.structs.types import SimConfig

from lgrl.explorllm.letters import (
    LETTER_THICKNESS,
    footprint_radius,
    skeleton_table,
    stroke_table,
)
from lgrl.explorllm.tabletop import camera
from lgrl.explorllm.tabletop.camera import CAMERA, CAMERA_HEIGHT, FAR, NEAR, field_of_view
from lgrl.explorllm.tabletop.layout_sampling import LayoutSampler
from lgrl.explorllm.tabletop.palette import COLORS, LAYOUTS, SPLITS
from lgrl.explorllm.tabletop.suction import SuctionPrimitives
from lgrl.geometry import quat_to_yaw, yaw_to_quat

IDENTITY_QUAT = (1.0, 0.0, 0.0, 0.0)


class LetterTabletopEnv(SuctionPrimitives, BaseEnv):  # type: ignore[misc]  # BaseEnv is untyped
    """**Task Description:**
    Base of the ExploRLLM tabletop tasks: three letters and three coloured bowls on a table, seen by a
    top-down RGB-D camera, manipulated by a floating suction cup with one-step pick / place
    primitives (:mod:`lgrl.explorllm.tabletop.suction`). Subclasses define the command,
    ``evaluate`` and the oracle's target.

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

    layout_samples: int = 128  # candidate layouts drawn per env for rejection sampling
    ao_settle_steps: int = 50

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
        self._strokes, self._stroke_mask = stroke_table(self.letter_names)
        self.layout_sampler = LayoutSampler(
            num_bowls=self.num_bowls,
            num_letters=self.num_letters,
            workspace_half=self.workspace_half,
            bowl_outer_radius=self.bowl_outer_radius,
            letter_radius=torch.tensor([footprint_radius(n) for n in self.letter_names]),
            skeletons=skeleton_table(self.letter_names),
            samples=self.layout_samples,
        )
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
        fov = field_of_view(self.workspace_half + 0.02)
        # Image right = world +x, image up = world +y (a map view).
        pose = sapien_utils.look_at(
            eye=[0.0, 0.0, CAMERA_HEIGHT], target=[0.0, 0.0, 0.0], up=[0, 1, 0]
        )
        size = self.camera_size
        return [CameraConfig(CAMERA, pose, size, size, fov, NEAR, FAR)]

    @property
    def _default_human_render_camera_configs(self) -> CameraConfig:
        pose = sapien_utils.look_at(eye=[0.0, -0.55, 0.65], target=[0.0, 0.0, 0.0])
        return CameraConfig("render_camera", pose, 512, 512, 1.0, 0.01, 10)

    def _load_agent(self, options: dict[str, Any]) -> None:
        super()._load_agent(options)  # robot_uids="none": no agent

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
            xy, yaw = self.layout_sampler.sample(self.letter_ids[todo], self.layout)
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

    def _place_objects(self, idx: torch.Tensor, xy: torch.Tensor, yaw: torch.Tensor) -> None:
        b, n_b, n_l = len(idx), self.num_bowls, self.num_letters
        upright = torch.tensor(IDENTITY_QUAT).expand(b, 4)
        for j, bowl in enumerate(self.bowls):
            p = torch.zeros(b, 3)
            p[:, :2] = xy[:, j]
            self._set_pose(bowl, idx, p, upright)
        # Every letter starts parked off-camera at the table's edge; the episode's three move in.
        for k, letter in enumerate(self.letters):
            park = torch.tensor([-0.5 + 0.1 * k, -0.5, LETTER_THICKNESS / 2]).expand(b, 3)
            self._set_pose(letter, idx, park.clone(), upright)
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

    def command(self) -> torch.Tensor:
        """The interpreted command as integers (N, c); per task."""
        raise NotImplementedError

    def oracle_target(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(slot, bowl), each (N,): the letter a scripted expert moves next and the bowl it goes
        in (read by :func:`lgrl.explorllm.tabletop.oracle.oracle_action`); per task."""
        raise NotImplementedError

    # ------------------------------------------------------------------ camera
    def camera_matrices(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The top-down camera's OpenCV intrinsics (N, 3, 3) and world->camera extrinsics
        (N, 3, 4), read from the sensor (not assumed)."""
        params = self._sensors[CAMERA].get_params()
        return params["intrinsic_cv"].float().cpu(), params["extrinsic_cv"].float().cpu()

    def world_to_pixel(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:func:`lgrl.explorllm.tabletop.camera.world_to_pixel` with this env's camera."""
        return camera.world_to_pixel(points, *self.camera_matrices())

    def pixel_to_world(self, uv: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """:func:`lgrl.explorllm.tabletop.camera.pixel_to_world` with this env's camera."""
        return camera.pixel_to_world(uv, depth, *self.camera_matrices())

    def xy_to_pixel(self, xy: torch.Tensor, z: float = 0.0) -> torch.Tensor:
        """:func:`lgrl.explorllm.tabletop.camera.xy_to_pixel` with this env's camera."""
        return camera.xy_to_pixel(xy, *self.camera_matrices(), z=z)

    def pixel_to_xy(self, uv: torch.Tensor, z: float = 0.0) -> torch.Tensor:
        """:func:`lgrl.explorllm.tabletop.camera.pixel_to_xy` with this env's camera."""
        return camera.pixel_to_xy(uv, *self.camera_matrices(), z=z)

    # ------------------------------------------------------------------ gym plumbing
    def _step_action(self, action: Any) -> torch.Tensor | None:
        """One RL step = one primitive: ``action`` is (k, x, y) per env; k < 0.5 picks."""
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

    def get_state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = self.scene.get_sim_state()  # no agent, so no controller state
        return state

    #: Reward for each letter the step brought into the bowl the command wants it in (taking one
    #: out costs as much), divided by the number of letters; 0 where the command has one move, so
    #: that its success is the only progress.
    progress_reward = 0.0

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
