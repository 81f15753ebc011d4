"""Environment checks behind ``lgrl doctor``: versions, Vulkan device, rendering, simulator speed."""

from __future__ import annotations

import platform
import statistics
import time
from dataclasses import asdict, dataclass
from typing import Any

import torch

from lgrl.envs.batched import make_env
from lgrl.errors import VulkanUnavailableError
from lgrl.provenance import package_version

VULKAN_FIX = (
    "no usable Vulkan device; ManiSkill needs one even for state-only simulation. Fix: run "
    "'bash scripts/setup.sh' (installs Mesa >= 25 lavapipe from bookworm-backports) or install your "
    "GPU's Vulkan driver"
)


@dataclass
class DoctorReport:
    python: str
    torch: str
    mani_skill: str
    sapien: str
    cuda_available: bool
    vulkan_device: str
    render_ok: bool
    render_error: str | None
    task: str
    sps_1_worker: float
    sps_2_workers: float

    @property
    def scaling(self) -> float:
        return self.sps_2_workers / self.sps_1_worker if self.sps_1_worker else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "scaling_2_vs_1": round(self.scaling, 3)}


def vulkan_device_name() -> str:
    """Name of the first Vulkan device SAPIEN supports; raises VulkanUnavailableError when none."""
    try:
        import sapien

        summary = sapien.render.get_device_summary()
        # Creating a render system proves the device works, not just that it was enumerated.
        sapien.render.RenderSystem(sapien.Device("cuda" if torch.cuda.is_available() else "cpu"))
    except Exception as err:  # SAPIEN raises plain RuntimeError for a missing driver
        raise VulkanUnavailableError(f"{VULKAN_FIX} ({str(err).strip()})") from None
    return _first_supported_device(summary)


def _first_supported_device(summary: str) -> str:
    """Parse SAPIEN's device summary ("GPU: <name>" blocks with a "Supported: 1" line)."""
    name = None
    for line in summary.splitlines():
        key, _, value = line.strip().partition(":")
        if key == "GPU":
            name = value.strip()
        elif key == "Supported" and value.strip() == "1" and name:
            return name
    raise VulkanUnavailableError(VULKAN_FIX)


def check_render(task_id: str) -> str | None:
    """Render one RGB frame; returns None on success or the error text."""
    try:
        with make_env(task_id, 1, render_mode="rgb_array") as env:
            env.reset(seed=0)
            frame = env.render()
        if frame.ndim != 4 or frame.shape[-1] != 3 or frame.max() == 0:
            return f"unexpected frame of shape {frame.shape}"
        return None
    except Exception as err:
        return str(err).splitlines()[0] if str(err) else type(err).__name__


def measure_sps(
    task_id: str, worker_counts: tuple[int, ...], steps: int = 600, rounds: int = 3
) -> list[float]:
    """Median env steps/s (summed over envs) with random actions, one figure per worker count.

    The envs are built once and timed in interleaved rounds (1 worker, 2 workers, 1, 2, ...), so
    a change in machine load during the check touches every configuration alike.
    """
    envs = [make_env(task_id, n) for n in worker_counts]
    generator = torch.Generator().manual_seed(0)
    samples: list[list[float]] = [[] for _ in envs]
    try:
        for env in envs:
            env.reset(seed=0)
            for _ in range(20):  # warm-up: first steps pay for lazy initialisation
                env.step(torch.rand(env.num_envs, env.action_dim, generator=generator) * 2 - 1)
        for _ in range(rounds):
            for env, times in zip(envs, samples, strict=True):
                count = max(1, steps // rounds // env.num_envs)
                actions = (
                    torch.rand(count, env.num_envs, env.action_dim, generator=generator) * 2 - 1
                )
                start = time.perf_counter()
                for action in actions:
                    env.step(action)
                times.append(count * env.num_envs / (time.perf_counter() - start))
    finally:
        for env in envs:
            env.close()
    return [statistics.median(times) for times in samples]


def run_doctor(task_id: str = "PickCube-v1", steps: int = 1200) -> DoctorReport:
    """All checks; raises VulkanUnavailableError (one line with the fix) when no device exists."""
    device = vulkan_device_name()
    render_error = check_render(task_id)
    sps_1, sps_2 = measure_sps(task_id, (1, 2), steps)
    return DoctorReport(
        python=platform.python_version(),
        torch=torch.__version__,
        mani_skill=package_version("mani-skill"),
        sapien=package_version("sapien"),
        cuda_available=torch.cuda.is_available(),
        vulkan_device=device,
        render_ok=render_error is None,
        render_error=render_error,
        task=task_id,
        sps_1_worker=round(sps_1, 1),
        sps_2_workers=round(sps_2, 1),
    )
