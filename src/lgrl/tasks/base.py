"""The tabletop set-up that lgrl's tasks built from code share, written once.

Every such task is a Panda on ManiSkill's table: the robot at the table's edge, a 128 x 128
observation camera and a 512 x 512 render camera looking at the workspace, and a dense reward
whose largest value is its success reward. :class:`TableTopTask` holds that machinery; a task
subclasses it, names its camera viewpoints and its largest dense reward as class attributes, and
builds, places and measures only its own objects.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import sapien
import torch
from mani_skill.agents.robots import Panda
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.scene_builder.table import TableSceneBuilder

Vec3 = tuple[float, float, float]


class TableTopTask(BaseEnv):  # type: ignore[misc]  # BaseEnv is untyped
    """A Panda task on ManiSkill's table scene.

    A subclass sets the class attributes below and, on top of ManiSkill's ``evaluate`` and
    ``compute_dense_reward``:

    - ``_load_scene``: calls this class's first (the table), then builds its objects;
    - ``_initialize_episode``: calls this class's first (the table and the robot's noisy rest
      pose), then places its objects (and may set its own robot start);
    - ``_get_obs_task_state``: its objects' entries of a state observation.
    """

    SUPPORTED_ROBOTS = ["panda"]
    agent: Panda

    #: Where the observation camera (``base_camera``) stands and the point it looks at (world, m).
    base_camera_eye: ClassVar[Vec3]
    base_camera_target: ClassVar[Vec3]
    #: The same for the camera ``render()`` uses (``render_camera``).
    render_camera_eye: ClassVar[Vec3]
    render_camera_target: ClassVar[Vec3]
    #: The dense reward on success, its largest value: the normalised dense reward divides by it.
    max_dense_reward: ClassVar[float]

    def __init__(
        self,
        *args: Any,
        robot_uids: str = "panda",
        robot_init_qpos_noise: float = 0.02,
        **kwargs: Any,
    ) -> None:
        #: Std (rad) of the Gaussian noise on each joint of the robot's start pose.
        self.robot_init_qpos_noise = robot_init_qpos_noise
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    @property
    def _default_sensor_configs(self) -> list[CameraConfig]:
        pose = sapien_utils.look_at(eye=self.base_camera_eye, target=self.base_camera_target)
        return [CameraConfig("base_camera", pose, 128, 128, np.pi / 2, 0.01, 100)]

    @property
    def _default_human_render_camera_configs(self) -> CameraConfig:
        pose = sapien_utils.look_at(eye=self.render_camera_eye, target=self.render_camera_target)
        return CameraConfig("render_camera", pose, 512, 512, 1, 0.01, 100)

    def _load_agent(self, options: dict[str, Any]) -> None:
        # Where TableSceneBuilder puts the Panda: at the table's edge, facing along +x.
        super()._load_agent(options, sapien.Pose(p=[-0.615, 0, 0]))

    def _load_scene(self, options: dict[str, Any]) -> None:
        """Build the table and the ground; a subclass builds its objects after calling this."""
        self.table_scene = TableSceneBuilder(self, robot_init_qpos_noise=self.robot_init_qpos_noise)
        self.table_scene.build()

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict[str, Any]) -> None:
        """Reset the table and put the robot in ManiSkill's rest pose, each joint perturbed by
        N(0, ``robot_init_qpos_noise``); a subclass places its objects after calling this."""
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)

    def _get_obs_extra(self, info: dict[str, Any]) -> dict[str, torch.Tensor]:
        """The TCP's pose, and in the state observation modes the task's own entries."""
        obs = dict(tcp_pose=self.agent.tcp.pose.raw_pose)
        if "state" in self.obs_mode:
            obs.update(self._get_obs_task_state(info))
        return obs

    def _get_obs_task_state(self, info: dict[str, Any]) -> dict[str, torch.Tensor]:
        """The task's entries of a state observation (its objects' poses, relative positions)."""
        raise NotImplementedError

    def compute_normalized_dense_reward(
        self, obs: Any, action: torch.Tensor, info: dict[str, Any]
    ) -> torch.Tensor:
        """The dense reward divided by ``max_dense_reward``: at most 1, reached on success."""
        reward: torch.Tensor = self.compute_dense_reward(obs=obs, action=action, info=info)
        return reward / self.max_dense_reward
