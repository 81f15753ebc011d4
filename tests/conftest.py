"""Shared fixtures: simulator envs are costly to build, so sim tests reuse module-scoped ones."""

from __future__ import annotations

import os
import tempfile

import pytest

# Keep test processes from oversubscribing the few cores CI machines have.
os.environ.setdefault("OMP_NUM_THREADS", "1")
# Caches (LLM answers, the task listing) go to a folder of this test session, not the user's home.
os.environ["LGRL_CACHE_DIR"] = tempfile.mkdtemp(prefix="lgrl-test-cache-")


@pytest.fixture(scope="module")
def pick_cube_env():
    from lgrl.envs.batched import make_env

    env = make_env("PickCube-v1", 1)
    yield env
    env.close()
