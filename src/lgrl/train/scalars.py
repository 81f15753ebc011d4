"""An evaluation row as TensorBoard scalars, named the same way for every method's runs."""

from __future__ import annotations

from collections.abc import Mapping

from torch.utils.tensorboard import SummaryWriter


def log_eval_row(writer: SummaryWriter, row: Mapping[str, float]) -> None:
    """Every entry but ``step`` at the row's step: ``eval/<key>``, or the key itself where it
    names its own group (``selector/...``)."""
    for key, value in row.items():
        if key != "step":
            writer.add_scalar(key if "/" in key else f"eval/{key}", value, row["step"])
