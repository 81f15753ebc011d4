"""Plans with known errors: derived from any plan, validated, trained as plan sets of their own."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from lgrl.bench import runner
from lgrl.bench.plan_error_plot import parse_error
from lgrl.bench.plan_errors import PlanError, plan_errors, single_alternative, with_error
from lgrl.cli.main import main
from lgrl.envs.registry import get_adapter
from lgrl.planning.plan import plan_problems
from lgrl.planning.store import load_plan
from lgrl.primitives.transport import TransportSpec, transport_goal
from lgrl.train.config import TrainConfig
from lgrl.train.rundir import RunDir
from test_bench import fake_run

PICK = "PickCube-v1"


@pytest.mark.parametrize("task", ["PickCube-v1", "StackCube-v1", "PegInsertionSide-v1",
                                  "PutBoxInCupboard-v1", "OpenDrawer-v1"])  # fmt: skip
def test_every_derived_plan_is_a_valid_plan_of_its_task(task: str) -> None:
    plan = single_alternative(load_plan(task))
    errors = plan_errors(plan)
    scene = get_adapter(task).scene()
    kinds = {e.kind for e in errors}
    assert "shift" in kinds  # every pick and transport can be displaced
    for error in errors:
        derived = with_error(plan, error)
        assert plan_problems(scene, derived) == []
        assert all(len(step.alternatives) == 1 for step in derived.primitives)
        assert derived.provenance.model_dump()["derived_error"] == error.describe()
        assert parse_error(error.name) is not None


def test_errors_follow_the_steps_not_a_list_of_tasks() -> None:
    peg = {e.kind for e in plan_errors(single_alternative(load_plan("PegInsertionSide-v1")))}
    assert peg == {"shift", "turn"}  # INSERT aligns axes: turns; no PLACE: no release errors
    stack = {e.kind for e in plan_errors(single_alternative(load_plan("StackCube-v1")))}
    assert "release" in stack  # StackCube places cube A


def test_a_shift_moves_the_transport_target_by_exactly_that() -> None:
    plan = single_alternative(load_plan(PICK))
    shifted = with_error(plan, PlanError(1, "shift", 0.04, "y"))
    spec = shifted.primitives[1].alternatives[0].spec
    assert isinstance(spec, TransportSpec) and spec.shift == (0.0, 0.04, 0.0)
    adapter = get_adapter(PICK)
    state = adapter.layout().unpack(torch.zeros(1, adapter.layout().size))
    state["pose/Cube"][:, 3] = 1.0
    state["goal_pos"][:] = torch.tensor([0.1, 0.0, 0.2])
    frames = adapter.frames(state)
    grasp = torch.tensor([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])
    before = transport_goal(plan.primitives[1].alternatives[0].spec, frames, grasp)  # type: ignore[arg-type]
    after = transport_goal(spec, frames, grasp)
    moved = after.object_pose[:, :3] - before.object_pose[:, :3]
    torch.testing.assert_close(moved, torch.tensor([[0.0, 0.04, 0.0]]))


def test_an_error_beyond_the_plan_schema_is_refused() -> None:
    plan = single_alternative(load_plan(PICK))
    with pytest.raises(ValueError, match="shift"):
        with_error(plan, PlanError(1, "shift", 0.6, "x"))


def test_the_benchmark_trains_each_derived_plan_and_draws_success_against_size(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    trained: dict[str, str | None] = {}

    def train_run(config: TrainConfig, run_dir: RunDir, resume: bool) -> None:
        trained[run_dir.root.parent.parent.name] = config.plan
        fake_run(run_dir.root, [0, 100], [0.0, 0.5], 0.0, 30.0)

    monkeypatch.setattr(runner, "train_run", train_run)
    out = tmp_path / "bench"
    argv = ["bench", "plan-errors", "--tasks", PICK, "--kinds", "shift", "--axes", "z"]
    argv += ["--shifts", "0.02", "0.04", "--steps", "100", "--out", str(out)]
    argv += ["--record", str(tmp_path / "rows")]
    assert main(argv) == 0
    names = ["exact", "s1-shift-z+0.02", "s1-shift-z+0.04", "s2-shift-z+0.02", "s2-shift-z+0.04"]
    assert sorted(trained) == names
    for name, plan in trained.items():  # each run trains its own derived plan file
        assert plan is not None and Path(plan) == (out / "plans" / PICK / f"{name}.json").resolve()
    recorded = json.loads((out / "bench.json").read_text())
    assert recorded["experiment"] == "plan-errors"
    assert (out / "plan_errors.png").stat().st_size > 0
    assert sorted(p.name for p in (tmp_path / "rows" / PICK).iterdir()) == names
    # The same command again resumes: nothing is trained twice.
    trained.clear()
    assert main(argv) == 0
    assert trained == {}
    # The rows alone give the table and the success-against-size figure.
    capsys.readouterr()
    figure = tmp_path / "from-rows.png"
    assert main(["bench", "report", str(tmp_path / "rows"), "--plot", str(figure)]) == 0
    assert capsys.readouterr().out.startswith("# Plan errors")
    assert figure.stat().st_size > 0


def test_the_grid_keeps_the_kinds_axes_and_steps_asked_for() -> None:
    from lgrl.bench.plan_error_bench import ErrorGrid, derived_plans

    grid = ErrorGrid(kinds=("shift",), axes=("x", "y"), shifts=(0.04,), in_steps=(2,))
    names = sorted(derived_plans(load_plan(PICK), grid))
    assert names == ["exact", "s2-shift-x+0.04", "s2-shift-y+0.04"]
