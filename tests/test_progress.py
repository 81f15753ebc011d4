"""Training progress without a terminal is lines, one per evaluation (and a heartbeat at most
every 30 s), not tqdm's redraws; on a terminal it is tqdm's bar."""

from __future__ import annotations

import io

import pytest

from lgrl.train import progress as progress_module
from lgrl.train.progress import Progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_without_a_terminal_a_run_prints_one_line_per_evaluation() -> None:
    log = io.StringIO()  # a file: not a terminal
    bar = Progress(20_000, 0, "PickCube-v1 LGRL-TD3", stream=log)
    for evaluation in range(5):
        bar.report(eval=f"{evaluation / 4:.2f}", llm_only="0.25", sps="25")
        for _ in range(4_000):
            bar.update(1)
    bar.close()
    lines = log.getvalue().splitlines()
    assert len(lines) == 5, lines
    assert "\r" not in log.getvalue()
    assert lines[0] == "PickCube-v1 LGRL-TD3: step 0/20000, eval 0.00, llm_only 0.25, sps 25"
    assert lines[-1].startswith("PickCube-v1 LGRL-TD3: step 16000/20000, eval 1.00")


def test_a_slow_run_without_a_terminal_says_it_is_alive_every_30_s(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    now = [0.0]
    monkeypatch.setattr(progress_module.time, "monotonic", lambda: now[0])
    log = io.StringIO()
    bar = Progress(1_000, 0, "StackCube-v1 RLPD", stream=log)
    bar.report(eval="0.00")
    for _ in range(100):  # 100 steps, one per 2 s: 200 s between two evaluations
        now[0] += 2.0
        bar.update(1)
    lines = log.getvalue().splitlines()
    assert len(lines) == 1 + 200 // 30
    assert lines[1] == "StackCube-v1 RLPD: step 15/1000 (last evaluation: eval 0.00)"


def test_on_a_terminal_it_is_a_bar_with_the_evaluation_as_postfix() -> None:
    screen = Terminal()
    bar = Progress(100, 0, "PickCube-v1 LGRL-TD3", stream=screen)
    bar.report(eval="0.50")
    bar.update(100)
    bar.close()
    text = screen.getvalue()
    assert "\r" in text and "100/100" in text and "eval=0.50" in text
