"""The robot's facts in one place: joints, TCP, gripper values and the action layout.

Every task runs ManiSkill's Panda with ``pd_ee_delta_pose`` today; code that needs a joint count,
the gripper's open value or where the gripper sits in an action reads it from here, so another arm
is one more :class:`RobotDescription`.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RobotDescription:
    #: ManiSkill's robot uid.
    uid: str
    #: Arm joints: the first ``arm_joints`` entries of qpos / qvel.
    arm_joints: int
    #: Finger joints: the last ``finger_joints`` entries of qpos; their sum is the opening (m).
    finger_joints: int
    #: Name of the TCP link (ManiSkill's ``agent.tcp``).
    tcp_link: str
    #: Gripper action values.
    gripper_open: float
    gripper_closed: float
    #: Layout of a ``pd_ee_delta_pose`` action: position delta (3), rotation vector (3), gripper.
    action_dim: int = 7
    gripper_index: int = 6

    @property
    def position_slice(self) -> slice:
        return slice(0, 3)

    @property
    def rotation_slice(self) -> slice:
        return slice(3, 6)


PANDA = RobotDescription(
    uid="panda",
    arm_joints=7,
    finger_joints=2,
    tcp_link="panda_hand_tcp",
    gripper_open=1.0,
    gripper_closed=-1.0,
)
