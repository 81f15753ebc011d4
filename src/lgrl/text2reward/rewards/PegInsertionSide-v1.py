# Reference reward for PegInsertionSide-v1 in the Text2Reward format: compute_dense_reward(env, action).
# Provenance: written by the lgrl developers, by hand, from the environment description that
# `lgrl reward show PegInsertionSide-v1` prints, as a reference reward for the Text2Reward baseline.
# It is NOT model output. Like any reward file it runs only inside lgrl's sandbox.
# (Sandboxed code cannot import typing, so the file opts out of the type checker.)
# mypy: ignore-errors
import numpy as np


def along_and_across(point, origin, axis):
    """Signed distance of each point along the axis from the origin, and distance from the axis."""
    offset = point - origin
    along = np.sum(offset * axis, axis=-1)
    across = np.linalg.norm(offset - along[:, None] * axis, axis=-1)
    return along, across


def compute_dense_reward(env, action):
    peg, hole, robot = env.peg, env.hole, env.robot
    grasped = peg.is_grasped
    axis = hole.insertion_axis

    # Stage 1, reach: the TCP to a point between the peg's centre and its tail, which leaves
    # the head free to enter the hole.
    grasp_point = 0.5 * (peg.centroid + peg.near_end)
    tcp_to_grasp = np.linalg.norm(grasp_point - robot.tcp_position, axis=-1)
    reach = 1.0 - np.tanh(5.0 * tcp_to_grasp)

    # Stage 2, grasp: a flat bonus while the peg is held.
    grasp = grasped

    # Stage 3, line up: head and tail on the hole's axis, the peg pointing into the hole, the
    # head in front of the entrance (negative "along" values are on the peg's side of the box).
    head_along, head_across = along_and_across(peg.head, hole.centroid, axis)
    end_along, end_across = along_and_across(peg.end, hole.centroid, axis)
    entrance_along = np.sum((hole.entrance - hole.centroid) * axis, axis=-1)
    pointing = np.clip(np.sum(peg.major_axis * axis, axis=-1), 0.0, 1.0)
    on_axis = 1.0 - np.tanh(10.0 * (head_across + end_across))
    pre_insert = hole.entrance - 0.03 * axis
    head_to_pre = np.linalg.norm(peg.head - pre_insert, axis=-1)
    approach = 1.0 - np.tanh(5.0 * head_to_pre)
    line_up = pointing * (on_axis + approach)

    # Stage 4, insert: push the head from the entrance towards the hole's centre while it stays
    # within the hole's clearance (hole half side minus peg half width) of the axis.
    depth = np.clip((head_along - entrance_along) / np.maximum(-entrance_along, 1e-3), 0.0, 1.0)
    clearance = np.maximum(env.task.hole_radius - env.task.peg_half_size[:, 1], 0.0)
    centred = 1.0 - np.tanh(100.0 * np.maximum(head_across - clearance, 0.0))
    insert = 3.0 * depth * centred * pointing

    # Done: the head is inside the hole, close to its centre and within the clearance.
    inside = (head_along > -0.015) * (head_across < env.task.hole_radius) * (end_along < head_along)

    effort = 0.01 * np.sum(action[:, :6] ** 2, axis=-1)
    return reach + grasp + grasped * (line_up + insert) + 2.0 * inside - effort
