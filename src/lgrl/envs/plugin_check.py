"""What ``lgrl tasks`` runs of a task plug-in before listing it, without a simulator.

Listing a task reads only its words (``scene()``), so an adapter or a primitive whose code no
longer fits lgrl's API (a method that went, a renamed phase) used to pass ``lgrl tasks`` and fail
at the first ``lgrl eval`` with a traceback from deep inside the executor. Here the adapter's
``frames()`` run on a state of the adapter's own layout (zeros, identity rotations), the frames
are checked against the scene's names, and every step of its shipped plan gets its phase table
from its primitive; a failure is one line naming the task, the part and the file to fix.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from lgrl.envs.state import TaskState
from lgrl.errors import LgrlError, TaskDefinitionError
from lgrl.registration import where

if TYPE_CHECKING:
    from lgrl.envs.adapters.base import TaskAdapter


def layout_state(adapter: TaskAdapter, num_envs: int = 1) -> TaskState:
    """A state of the adapter's layout: zeros, with every 7-wide pose at the identity rotation."""
    values = {}
    for name, shape in adapter.layout().fields:
        value = torch.zeros((num_envs, *shape))
        if shape == (7,):
            value[:, 3] = 1.0  # [x, y, z, qw, qx, qy, qz]
        values[name] = value
    return TaskState(values)


def check_task(adapter: TaskAdapter) -> None:
    """Run the adapter's frames and its plan's phase tables once; :class:`TaskDefinitionError`
    in one line naming what failed and where."""
    task = adapter.task_id
    try:
        frames = adapter.frames(layout_state(adapter))
        scene = adapter.scene()
    except Exception as err:  # a user's code: whatever it raises is its error
        raise TaskDefinitionError(
            f"task {task}: its frames() fail on a state of its own layout "
            f"({type(err).__name__}: {err}); fix it in {where(type(adapter))}"
        ) from None
    for obj in scene.objects:
        frame = frames.get(obj.name)
        missing = (
            [obj.name]
            if frame is None
            else [f"{obj.name}.{k}" for k in obj.keypoints if k not in frame.keypoints]
            + [f"{obj.name}.{a}" for a in obj.axes if a not in frame.axes]
        )
        if missing:
            raise TaskDefinitionError(
                f"task {task}: its frames() give no frame for {missing[0]}, which its scene "
                f"names; fix it in {where(type(adapter))}"
            )
    _check_phase_tables(adapter)


def _check_phase_tables(adapter: TaskAdapter) -> None:
    from lgrl.planning.store import load_plan
    from lgrl.primitives.base import Phase
    from lgrl.primitives.registry import primitive_of

    try:
        plan = load_plan(adapter.task_id)
    except LgrlError:  # no shipped plan, or one `lgrl plan` reports on: not this check's
        return
    overrides = adapter.profile().residual.executor.primitive_params
    for step in plan.primitives:
        primitive = primitive_of(step)
        try:
            params = primitive.make_params(overrides.get(primitive.name, {}))
            rows = primitive.phase_rows(step, params, adapter.robot)
            missing = [phase.name for phase in Phase if phase not in rows]
        except Exception as err:  # a user's code: whatever it raises is its error
            raise TaskDefinitionError(
                f"task {adapter.task_id}: primitive {primitive.name!r} fails to give the phase "
                f"table of {step.signature()} ({type(err).__name__}: {err}); fix it in "
                f"{where(type(primitive))}"
            ) from None
        if missing:
            raise TaskDefinitionError(
                f"task {adapter.task_id}: primitive {primitive.name!r} gives no phase row for "
                f"{missing[0]} in {step.signature()}; fix it in {where(type(primitive))}"
            )
