"""The benchmark folder: one place that names its files, for the runner, the report and the CLI.

```
DIR/bench.json                 the settings the benchmark was started with (compared on re-runs)
DIR/demos/TASK-nN.npz          RLPD's demonstrations, made once per task and count
DIR/runs/TASK/PLANSET/METHOD/sSEED/    one ordinary run directory (lgrl.train.rundir) per run
DIR/runs/TASK/PLANSET/METHOD/sSEED.lock  the claim of the process training it (lgrl.bench.claim)
DIR/curves.csv                 every evaluation of every finished run
DIR/table.md                   success at fixed budgets, steps to the threshold, LLM-only, steps/s
DIR/sample_efficiency.png      the Fig. 3-style figure
```
"""

from __future__ import annotations

from pathlib import Path


class BenchDir:
    def __init__(self, root: str | Path):
        self.root = Path(root)

    @property
    def settings(self) -> Path:
        return self.root / "bench.json"

    @property
    def curves(self) -> Path:
        return self.root / "curves.csv"

    @property
    def table(self) -> Path:
        return self.root / "table.md"

    @property
    def plot(self) -> Path:
        return self.root / "sample_efficiency.png"

    def run(self, task: str, plan_set: str, method: str, seed: int) -> Path:
        return self.root / "runs" / task / plan_set / method / f"s{seed}"

    def demos(self, task: str, n: int) -> Path:
        return self.root / "demos" / f"{task}-n{n}.npz"
