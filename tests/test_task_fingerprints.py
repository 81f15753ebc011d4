"""Every built-in task shows planners and learners what it showed when the record was made: the
same scene text, object frames, observations, rewards and success under a fixed seed (see
``tests/task_fingerprint.py``; re-record only for an intended change, and say so in the commit)."""

from __future__ import annotations

import json
from typing import Any

import pytest
import torch

from task_fingerprint import RECORD, builtin_tasks, fingerprint

pytestmark = pytest.mark.sim

RECORDED: dict[str, dict[str, Any]] = json.loads(RECORD.read_text(encoding="utf-8"))


def test_the_record_covers_every_builtin_task() -> None:
    assert sorted(RECORDED) == sorted(builtin_tasks())


@pytest.mark.parametrize("task_id", sorted(RECORDED))
def test_task_is_unchanged_under_a_fixed_seed(task_id: str) -> None:
    now, then = fingerprint(task_id), RECORDED[task_id]
    assert now["scene"] == then["scene"]
    assert now["success"] == then["success"]
    for key in ("keypoints", "axes"):
        assert sorted(now[key]) == sorted(then[key]), key
        for ref, value in now[key].items():
            close = torch.allclose(torch.tensor(value), torch.tensor(then[key][ref]), atol=1e-4)
            assert close, ref
    for key in ("obs", "reward"):
        assert torch.allclose(torch.tensor(now[key]), torch.tensor(then[key]), atol=1e-4), key
