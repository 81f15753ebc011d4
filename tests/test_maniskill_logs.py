"""ManiSkill's log as lgrl shows it: a repeated warning once, the CUDA-rendering notice never."""

from __future__ import annotations

import logging

from lgrl.envs.batched import quiet_maniskill_logs


def _record(message: str) -> logging.LogRecord:
    return logging.LogRecord("mani_skill ", logging.WARNING, __file__, 1, message, None, None)


def test_a_repeated_warning_passes_once_and_the_cuda_notice_never() -> None:
    from mani_skill.utils.logging_utils import logger

    quiet_maniskill_logs()
    quiet_maniskill_logs()  # idempotent: one filter
    filters = [f for f in logger.filters if type(f).__name__ == "_ManiSkillLogFilter"]
    assert len(filters) == 1
    shown = [
        logger.filter(_record(m))
        for m in ("lgrl test: a warning", "lgrl test: a warning", "lgrl test: another")
    ]
    assert shown == [True, False, True]
    cuda = 'Requested to use render device "sapien_cuda", but CUDA device was not found.'
    assert not logger.filter(_record(cuda))
