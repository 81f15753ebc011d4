"""End-effector control over ManiSkill's ``pd_ee_delta_pose`` controller."""

from lgrl.control.ee import GRIPPER_CLOSED, GRIPPER_OPEN, EEDeltaPoseMapping

__all__ = ["EEDeltaPoseMapping", "GRIPPER_CLOSED", "GRIPPER_OPEN"]
