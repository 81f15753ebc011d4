"""The gpt4o plan set: LLM-TALE's GPT-4o answers, translated as data, shipped beside the
reference plans, errors kept."""

from __future__ import annotations

import json

import pytest

from lgrl.planning.llm_tale import RENAMES, TranslationError, answers, translate
from lgrl.planning.plan_sets import PLAN_SETS
from lgrl.planning.store import (
    PlanFileError,
    load_plan,
    plan_source,
    plan_to_json,
    shipped_plans_dir,
    validate_plan,
)


@pytest.mark.parametrize("task", list(RENAMES))
def test_each_shipped_gpt4o_plan_is_the_translation_of_its_answer(task: str) -> None:
    shipped = (shipped_plans_dir() / "gpt4o" / f"{task}.json").read_text(encoding="utf-8")
    assert shipped == plan_to_json(validate_plan(translate(task), task))
    plan = load_plan(plan_source(task, plan_set="gpt4o"), expected_task=task)
    assert plan.provenance.source == "llm" and plan.provenance.model == "gpt-4o"
    extra = plan.provenance.model_extra or {}
    assert "llm-tale/llm_tale" in extra["origin"]


def test_six_answers_no_umbrella() -> None:
    assert sorted(answers()) == sorted(t.key for t in RENAMES.values())
    assert len(RENAMES) == 6 and "TakeUmbrellaOutOfUmbrellaStand-v1" not in RENAMES
    with pytest.raises(PlanFileError, match="no plan for TakeUmbrellaOutOfUmbrellaStand-v1"):
        plan_source("TakeUmbrellaOutOfUmbrellaStand-v1", plan_set="gpt4o")


def test_the_stackcube_answers_mistake_is_kept() -> None:
    """GPT-4o puts cube A's centroid on cube B's centroid: wrong for the scene, kept as said."""
    plan = load_plan(plan_source("StackCube-v1", plan_set="gpt4o"))
    spec = plan.primitives[1].alternatives[0].spec.model_dump()
    assert (spec["object_keypoint"], spec["target_keypoint"]) == (
        "CubeA.centroid",
        "CubeB.centroid",
    )


def test_renames_are_recorded_in_the_provenance() -> None:
    data = translate("PegInsertionSide-v1")
    renamed = data["provenance"]["renamed"]
    assert any(line.startswith("Hole.major_axis -> Hole.insertion_axis") for line in renamed)
    pick, transport = data["primitives"]
    assert [a["spec"]["position"] for a in pick["alternatives"]] == [
        "Peg.near_end",
        "Peg.near_head",
    ]
    assert transport["mode"] == "INSERT" and transport["target"] == "Hole"


def test_code_lines_are_matched_never_evaluated(monkeypatch: pytest.MonkeyPatch) -> None:
    tampered = json.loads(json.dumps(answers()))
    tampered["pickcube"]["code"]["1"] = "robot.pick(__import__('os').system('true'))"
    monkeypatch.setattr("lgrl.planning.llm_tale.answers", lambda: tampered)
    with pytest.raises(TranslationError, match="cannot read the code line"):
        translate("PickCube-v1")


def test_a_plan_file_and_a_plan_set_together_are_refused() -> None:
    assert PLAN_SETS == ("reference", "gpt4o")
    with pytest.raises(PlanFileError, match="give one of them"):
        plan_source("PickCube-v1", "plan.json", "gpt4o")
    with pytest.raises(PlanFileError, match="unknown plan set 'gpt5'"):
        plan_source("PickCube-v1", plan_set="gpt5")


def test_lgrl_plan_reads_the_gpt4o_set(capsys: pytest.CaptureFixture[str]) -> None:
    from lgrl.cli.main import main

    assert main(["plan", "StackCube-v1", "--plan-set", "gpt4o", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    plan = printed.get("plan", printed)
    assert plan["provenance"]["model"] == "gpt-4o"
    assert main(["plan", "PickCube-v1", "--plan-set", "gpt4o", "--llm", "openai"]) == 2
    assert "--plan-set need --llm replay" in capsys.readouterr().err
