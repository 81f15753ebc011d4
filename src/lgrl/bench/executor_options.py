"""The options that say where a benchmark's runs train (``--executor local|ray`` and Ray's
cluster options), shared by ``lgrl bench`` and the table scripts in ``benchmarks/``."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # Ray loads only for --executor ray
    from lgrl.bench.executors import LocalExecutor, RayExecutor


def add_executor_options(parser: argparse.ArgumentParser) -> None:
    """``--executor``, ``--address``, ``--storage`` and ``--max-failures`` on ``parser``."""
    cluster = parser.add_argument_group(
        "cluster (--executor ray; docs/cluster.md)",
        "Each unfinished run becomes one Ray Tune trial with the resources it needs (its CPUs, "
        "or a GPU share), started again when its process or node dies. The run folders must be "
        "on a file system every node mounts.",
    )
    cluster.add_argument(
        "--executor",
        choices=("local", "ray"),
        default="local",
        help="local: every run in this process, one after another (default); ray: on a Ray "
        "cluster",
    )
    cluster.add_argument(
        "--address",
        metavar="HOST:PORT",
        help="the Ray head node (`ray start --head` prints it; default: a cluster of this machine)",
    )
    cluster.add_argument(
        "--storage",
        metavar="PATH|URI",
        help="where Ray keeps its experiment state: a folder every node sees, or a URI Ray "
        "takes such as s3://bucket/prefix (default: a temporary folder)",
    )
    cluster.add_argument(
        "--max-failures",
        type=int,
        default=3,
        metavar="N",
        help="restarts of a run whose process or node died (default 3)",
    )


def make_executor(args: argparse.Namespace, gpus_needed: bool) -> LocalExecutor | RayExecutor:
    """The executor the options name, checked before anything is written (a Ray cluster that
    cannot be reached, storage that cannot be written, GPUs the cluster lacks: one line)."""
    from lgrl.bench.executors import LocalExecutor, RayExecutor
    from lgrl.errors import InvalidOptionError

    if args.max_failures < 0:
        raise InvalidOptionError(f"--max-failures must be >= 0, got {args.max_failures}")
    if args.executor == "local":
        given = [f"--{n}" for n in ("address", "storage") if getattr(args, n) is not None]
        if given:
            raise InvalidOptionError(
                f"{' and '.join(given)} {'need' if len(given) > 1 else 'needs'} --executor ray"
            )
        return LocalExecutor()
    executor = RayExecutor(args.address, args.storage, args.max_failures)
    executor.check(gpus_needed)
    return executor
