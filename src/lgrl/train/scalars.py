"""TensorBoard scalars, named the same way for every method's runs.

A metric whose key names its own group (``losses/critic_loss``, ``train/grad_steps``,
``selector/...``) keeps it; a bare key goes under the group of where it comes from (``eval/`` for
evaluation rows, ``train/`` for the learner's metrics). Runs written before this rule
logged the learner's metrics as ``train/<key>`` whatever the key (``train/losses/q``,
``train/train/grad_steps``).
"""

from __future__ import annotations

from collections.abc import Mapping

from torch.utils.tensorboard import SummaryWriter


def scalar_name(key: str, group: str) -> str:
    """``group/key``, or ``key`` itself where it names its own group."""
    return key if "/" in key else f"{group}/{key}"


def log_eval_row(writer: SummaryWriter, row: Mapping[str, float]) -> None:
    """Every entry but ``step`` at the row's step."""
    for key, value in row.items():
        if key != "step":
            writer.add_scalar(scalar_name(key, "eval"), value, row["step"])


def log_train_metrics(writer: SummaryWriter, metrics: Mapping[str, float], step: int) -> None:
    """The learner's last update metrics at env step ``step``."""
    for key, value in metrics.items():
        writer.add_scalar(scalar_name(key, "train"), value, step)
