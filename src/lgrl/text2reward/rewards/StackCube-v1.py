# Reference reward for StackCube-v1 in the Text2Reward format: compute_dense_reward(env, action).
# Provenance: written by the lgrl developers, by hand, from the environment description that
# `lgrl reward show StackCube-v1` prints, as a reference reward for the Text2Reward baseline.
# It is NOT model output. Like any reward file it runs only inside lgrl's sandbox.
# (Sandboxed code cannot import typing, so the file opts out of the type checker.)
# mypy: ignore-errors
import numpy as np


def compute_dense_reward(env, action):
    a, b, robot = env.cube_a, env.cube_b, env.robot
    half = env.task.cube_half_size
    grasped = a.is_grasped

    # Stage 1, reach: bring the TCP to cube A's centre.
    tcp_to_a = np.linalg.norm(a.centroid - robot.tcp_position, axis=-1)
    reach = 1.0 - np.tanh(5.0 * tcp_to_a)

    # Stage 2, grasp: a flat bonus while A is held.
    grasp = grasped

    # Stage 3, carry: A's bottom face onto B's top face. While A is still off to the side, the
    # target height rises by up to 4 cm (smoothly), so A travels above B rather than into it.
    xy_offset = np.linalg.norm(a.centroid[:, :2] - b.centroid[:, :2], axis=-1)
    clearance = 0.04 * np.minimum(xy_offset / 0.03, 1.0)
    height_error = np.abs(a.bottom[:, 2] - (b.top[:, 2] + clearance))
    align = 1.0 - np.tanh(10.0 * xy_offset)
    lower = 1.0 - np.tanh(10.0 * height_error)
    carry = 2.0 * align * lower

    # Whether A rests on B: centred within half a cube and at the height of B's top.
    stacked = (xy_offset < half) * (np.abs(a.bottom[:, 2] - b.top[:, 2]) < 0.01)

    # Stage 4, release: on B, open the gripper, let go of A and keep the arm still.
    opened = np.clip(robot.gripper_opening / 0.08, 0.0, 1.0)
    speed = np.linalg.norm(robot.arm_joint_velocities, axis=-1)
    release = stacked * (opened + (1.0 - grasped) + (1.0 - np.tanh(5.0 * speed)))

    # The carry term counts while A is held or already on B, so letting go there loses nothing.
    held_or_stacked = np.maximum(grasped, stacked)
    effort = 0.01 * np.sum(action[:, :6] ** 2, axis=-1)
    return reach + grasp + held_or_stacked * carry + release - effort
