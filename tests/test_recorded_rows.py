"""Recorded benchmark rows carry the commit that made them; a row from other library code is not
passed off as this code's (issue 20, bug 3)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path
from types import ModuleType

import pytest

from lgrl.explorllm.train import ExplorllmConfig
from lgrl.provenance import code_tree

ROOT = Path(__file__).resolve().parents[1]


def table_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "explorllm_table", ROOT / "benchmarks" / "explorllm_table.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # a dataclass looks its module up while it is being defined
    spec.loader.exec_module(module)
    return module


def first_commit() -> str:
    out = subprocess.run(
        ["git", "-C", str(ROOT), "rev-list", "--max-parents=0", "HEAD"],
        capture_output=True,
        text=True,
        check=True,
    )
    return out.stdout.split()[0]


@pytest.fixture
def recorded(tmp_path: Path) -> tuple[Path, ExplorllmConfig]:
    cfg = ExplorllmConfig(steps=10)
    row = tmp_path / "SH-NO-eps0.2-s0"
    row.mkdir()
    (row / "config.json").write_text(json.dumps(asdict(cfg)))
    return row, cfg


def test_a_row_from_older_library_code_is_refused_unless_accepted(
    recorded: tuple[Path, ExplorllmConfig],
) -> None:
    row, cfg = recorded
    old = first_commit()
    assert code_tree(old) != code_tree()
    (row / "result.json").write_text(json.dumps({"success_rate": 0.5, "commit": old}))
    script = table_script()
    assert script.recorded_result(cfg, row.name, row.parent) is None
    kept = script.recorded_result(cfg, row.name, row.parent, accept_older=True)
    assert kept is not None and kept["older_code"] == old


def test_a_row_from_this_code_is_reused_as_it_is(recorded: tuple[Path, ExplorllmConfig]) -> None:
    row, cfg = recorded
    (row / "result.json").write_text(json.dumps({"success_rate": 0.5, "commit": "HEAD"}))
    kept = table_script().recorded_result(cfg, row.name, row.parent)
    assert kept is not None and "older_code" not in kept and kept["success_rate"] == 0.5


def test_a_process_names_the_commit_it_started_with(monkeypatch: pytest.MonkeyPatch) -> None:
    """A benchmark trains run after run in one process: a commit made meanwhile is not the code
    those runs were trained by."""
    from lgrl import provenance

    heads = iter(["aaa", "bbb"])
    monkeypatch.setattr(provenance, "git_commit", lambda path=None: next(heads))
    provenance.process_commit.cache_clear()
    try:
        assert provenance.collect()["git_commit"] == "aaa"
        assert provenance.collect()["git_commit"] == "aaa"  # HEAD is "bbb" by now
    finally:
        provenance.process_commit.cache_clear()


def test_retrain_names_rows_to_train_again_first_and_refuses_unknown_ones() -> None:
    script = table_script()
    rows = {Path(f"runs/{name}-s0"): ExplorllmConfig(steps=n) for n, name in enumerate("ABC")}
    kept = script.rows_to_train_first(rows, None, seed=0)
    assert [r.may_read_recorded for r in kept.values()] == [True, True, True]
    every = script.rows_to_train_first(rows, [], seed=0)
    assert [r.may_read_recorded for r in every.values()] == [False, False, False]
    named = script.rows_to_train_first(rows, ["C", "A"], seed=0)
    assert [out.name for out in named] == ["C-s0", "A-s0", "B-s0"]
    assert [r.may_read_recorded for r in named.values()] == [False, False, True]
    assert named[Path("runs/C-s0")].cfg.steps == 2
    with pytest.raises(SystemExit, match="no row D in this table; its rows are A, B, C"):
        script.rows_to_train_first(rows, ["D"], seed=0)
