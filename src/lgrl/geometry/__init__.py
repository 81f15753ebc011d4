"""Batched SE(3) and quaternion utilities (wxyz, as ManiSkill/SAPIEN) over a leading env dimension."""

from lgrl.geometry.se3 import (
    axis_angle_to_quat,
    matrix_to_quat,
    normalize,
    pose_apply,
    pose_compose,
    pose_inverse,
    quat_angle_between,
    quat_apply,
    quat_conjugate,
    quat_from_frame_axes,
    quat_multiply,
    quat_to_axis_angle,
    quat_to_matrix,
    quat_to_yaw,
    split_pose,
    yaw_to_quat,
)

__all__ = [
    "axis_angle_to_quat",
    "matrix_to_quat",
    "normalize",
    "pose_apply",
    "pose_compose",
    "pose_inverse",
    "quat_angle_between",
    "quat_apply",
    "quat_conjugate",
    "quat_from_frame_axes",
    "quat_multiply",
    "quat_to_axis_angle",
    "quat_to_matrix",
    "quat_to_yaw",
    "split_pose",
    "yaw_to_quat",
]
