"""TensorBoard names: a key that names its group keeps it, a bare key gets its source's group."""

from __future__ import annotations

from typing import Any, cast

from torch.utils.tensorboard import SummaryWriter

from lgrl.train.scalars import log_eval_row, log_train_metrics


class RecordingWriter:
    def __init__(self) -> None:
        self.scalars: list[tuple[str, float, int]] = []

    def add_scalar(self, tag: str, value: float, step: int) -> None:
        self.scalars.append((tag, value, step))


def test_learner_metrics_keep_their_own_group_and_eval_rows_get_eval() -> None:
    recorder = RecordingWriter()
    writer = cast(SummaryWriter, recorder)
    metrics = {"losses/critic_loss": 0.5, "train/grad_steps": 4.0, "alpha": 0.1}
    log_train_metrics(writer, metrics, 500)
    row: dict[str, Any] = {"step": 1000, "success_rate": 0.25, "selector/pick_0": 0.75}
    log_eval_row(writer, row)
    assert recorder.scalars == [
        ("losses/critic_loss", 0.5, 500),
        ("train/grad_steps", 4.0, 500),
        ("train/alpha", 0.1, 500),
        ("eval/success_rate", 0.25, 1000),
        ("selector/pick_0", 0.75, 1000),
    ]
