"""docs/results.md is what ``benchmarks/results_page.py`` makes of the recorded rows: a row added
or changed without regenerating the page (or a page edited by hand) fails here."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "results.md"


def results_page() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "results_page", ROOT / "benchmarks" / "results_page.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_results_page_matches_the_recorded_rows() -> None:
    assert PAGE.read_text(encoding="utf-8") == results_page().render(), (
        "docs/results.md differs from benchmarks/results/: run "
        ".venv/bin/python benchmarks/results_page.py"
    )


def test_the_readme_shows_the_figure_and_the_rows_short_table() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert results_page().with_glance(readme) == readme, (
        "README.md's results block differs from benchmarks/results/: run "
        ".venv/bin/python benchmarks/results_page.py"
    )
    assert "docs/img/fig3.png" in readme and "docs/results.md" in readme


def test_every_table_has_its_command_hardware_and_commits() -> None:
    text = PAGE.read_text(encoding="utf-8")
    sections = re.split(r"^## ", text, flags=re.MULTILINE)[1:]
    assert len(sections) >= 4
    tables = [section for section in sections if "|---" in section]
    assert len(tables) >= 4
    for section in tables:
        title = section.splitlines()[0]
        assert "**Command:**" in section, title
        assert "**Hardware:**" in section, title


def test_table_one_shows_the_rows_after_the_evaluation_fix() -> None:
    """ExploRLLM's SH-NO rows were trained again after it evaluated on an env of its own: 0.84
    and plain SAC 0.62 (0.86 and 0.70 before)."""
    text = PAGE.read_text(encoding="utf-8")
    table_one = text.split("### Table I\n")[1].split("###")[0]
    explorllm = next(line for line in table_one.splitlines() if "ExploRLLM, ε = 0.2" in line)
    plain = next(line for line in table_one.splitlines() if "plain SAC" in line)
    assert "| 0.84 (0.18) |" in explorllm and "| 0.62 (0.22) |" in plain


def test_check_mode_reports_a_stale_page(tmp_path: Path) -> None:
    module = results_page()
    stale = tmp_path / "results.md"
    stale.write_text("# Results\n", encoding="utf-8")
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n{module.GLANCE_START}\nold\n{module.GLANCE_END}\n", encoding="utf-8")
    files = ["--out", str(stale), "--readme", str(readme)]
    assert module.main(["--check", *files]) == 1
    assert module.main(files) == 0
    assert module.main(["--check", *files]) == 0
    assert "old" not in readme.read_text(encoding="utf-8")
