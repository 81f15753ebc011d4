"""``lgrl tasks``, ``lgrl doctor`` and ``lgrl rollout`` through the installed console script."""

from __future__ import annotations

import json

import pytest

from cli_helpers import error_lines, run_lgrl


def test_tasks_json_lists_the_three_tasks() -> None:
    proc = run_lgrl("tasks", "--json")
    assert proc.returncode == 0, proc.stderr
    entries = {e["id"]: e for e in json.loads(proc.stdout)}
    assert {"PickCube-v1", "StackCube-v1", "PegInsertionSide-v1"} <= set(entries)
    peg = {o["name"]: o for o in entries["PegInsertionSide-v1"]["objects"]}["Peg"]
    assert {"head", "end", "centroid"} <= set(peg["keypoints"])
    assert "major_axis" in peg["axes"]
    assert all(e["instruction"] for e in entries.values())
    # One listing for both methods' tasks: the ExploRLLM tabletop ones say so.
    assert entries["PickCube-v1"]["method"] == "lgrl"
    tabletop = {i: e for i, e in entries.items() if e["method"] == "explorllm"}
    assert set(tabletop) == {"PlaceLetterInBowl-v1", "LettersToBowls-v1"}
    assert tabletop["LettersToBowls-v1"]["episode_steps"] == 20


def test_tasks_text_output() -> None:
    proc = run_lgrl("tasks")
    assert proc.returncode == 0
    assert "PegInsertionSide-v1" in proc.stdout and "keypoints:" in proc.stdout


@pytest.mark.parametrize(
    "command", [["doctor", "--task", "NoSuchTask-v1"], ["rollout", "NoSuchTask-v1"]]
)
def test_unknown_task_fails_with_one_line(command: list[str]) -> None:
    proc = run_lgrl(*command)
    assert proc.returncode == 2
    lines = error_lines(proc)
    assert len(lines) == 1, proc.stderr
    assert (
        "NoSuchTask-v1" in lines[0]
        and "PickCube-v1" in lines[0]
        and "PegInsertionSide-v1" in lines[0]
    )


@pytest.mark.sim
def test_doctor_json_names_a_vulkan_device() -> None:
    proc = run_lgrl("doctor", "--json", "--steps", "100")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["vulkan_device"]
    assert report["render_ok"] is True
    assert report["sps_1_worker"] > 0 and report["sps_2_workers"] > 0


@pytest.mark.sim
def test_doctor_without_vulkan_fails_with_the_fix() -> None:
    proc = run_lgrl("doctor", env={"VK_ICD_FILENAMES": "/nonexistent/icd.json"})
    assert proc.returncode == 2
    lines = error_lines(proc)
    assert len(lines) == 1 and "Vulkan" in lines[0] and "setup.sh" in lines[0]


@pytest.mark.sim
def test_rollout_json() -> None:
    proc = run_lgrl("rollout", "PickCube-v1", "--policy", "zero", "--episodes", "2", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["episodes"] == 2 and 0.0 <= summary["success_rate"] <= 1.0
