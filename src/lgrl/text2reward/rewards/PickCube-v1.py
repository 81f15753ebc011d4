# Reference reward for PickCube-v1 in the Text2Reward format: compute_dense_reward(env, action).
# Provenance: written by the lgrl developers, by hand, from the environment description that
# `lgrl reward show PickCube-v1` prints, as a reference reward for the Text2Reward baseline.
# It is NOT model output. Like any reward file it runs only inside lgrl's sandbox.
# (Sandboxed code cannot import typing, so the file opts out of the type checker.)
# mypy: ignore-errors
import numpy as np


def compute_dense_reward(env, action):
    cube, goal, robot = env.cube, env.goal, env.robot
    grasped = cube.is_grasped

    # Stage 1, reach: bring the TCP to the cube's centre.
    tcp_to_cube = np.linalg.norm(cube.centroid - robot.tcp_position, axis=-1)
    reach = 1.0 - np.tanh(5.0 * tcp_to_cube)

    # Stage 2, grasp: a flat bonus while the cube is held.
    grasp = grasped

    # Stage 3, carry: move the held cube's centre to the goal point.
    cube_to_goal = np.linalg.norm(goal.position - cube.centroid, axis=-1)
    carry = 2.0 * (1.0 - np.tanh(5.0 * cube_to_goal)) * grasped

    # Stage 4, settle: at the goal, hold the cube with the arm still.
    at_goal = (cube_to_goal < 0.025) * grasped
    speed = np.linalg.norm(robot.arm_joint_velocities, axis=-1)
    settle = at_goal * (1.0 + (1.0 - np.tanh(5.0 * speed)))

    # Small cost on large actions, for smooth motion.
    effort = 0.01 * np.sum(action[:, :6] ** 2, axis=-1)
    return reach + grasp + carry + settle - effort
