"""Task adapters for the ManiSkill3 tasks lgrl supports."""

from lgrl.envs.adapters.base import TaskAdapter
from lgrl.envs.adapters.cubes import PickCubeAdapter, StackCubeAdapter
from lgrl.envs.adapters.peg_insertion import PegInsertionSideAdapter

__all__ = ["PegInsertionSideAdapter", "PickCubeAdapter", "StackCubeAdapter", "TaskAdapter"]
