"""``lgrl doctor``: is this machine ready to simulate, and how fast?"""

from __future__ import annotations

import argparse
import json

from lgrl.cli._args import positive_int


def register(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], common: argparse.ArgumentParser
) -> None:
    p = sub.add_parser(
        "doctor",
        parents=[common],
        help="check versions, the Vulkan device, rendering and simulator speed",
        description="Check versions, the Vulkan device, rendering and simulator steps/s with 1 and "
        "2 worker processes. Exits non-zero with the fix when no Vulkan device is usable.",
    )
    p.add_argument("--task", default="PickCube-v1", help="task to benchmark (default: %(default)s)")
    p.add_argument(
        "--steps", type=positive_int, default=1200, help="timed env steps per measurement"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lgrl.doctor import run_doctor
    from lgrl.envs.registry import get_adapter

    get_adapter(args.task)  # an unknown task fails before the slow checks
    report = run_doctor(args.task, args.steps)
    if args.json:
        print(json.dumps(report.to_dict()))
        return 0
    rows = [
        ("python", report.python),
        ("torch", report.torch + (" (CUDA available)" if report.cuda_available else " (CPU)")),
        ("mani-skill", report.mani_skill),
        ("sapien", report.sapien),
        ("vulkan device", report.vulkan_device),
        ("rendering", "ok" if report.render_ok else f"FAILED: {report.render_error}"),
        (f"{report.task} steps/s, 1 worker", f"{report.sps_1_worker:.0f}"),
        (
            f"{report.task} steps/s, 2 workers",
            f"{report.sps_2_workers:.0f} ({report.scaling:.2f}x)",
        ),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    return 0
