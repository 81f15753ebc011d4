"""``lgrl plan``: stored plans, LLM planning against a local fake server, and one-line failures."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import time

import pytest

from lgrl.cli.main import main
from lgrl.planning import load_plan
from lgrl.planning.store import shipped_plan_path
from llm_server import FakeLLMServer, Reply, ScriptedPlanners

KEY = "sk-cli-secret-777"


@pytest.fixture
def env(monkeypatch, tmp_path):
    """A key in the environment and a private cache folder."""
    monkeypatch.setenv("LGRL_LLM_API_KEY", KEY)
    monkeypatch.setenv("LGRL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("LGRL_LLM_BASE_URL", raising=False)
    return tmp_path


def test_json_shows_two_pick_alternatives_for_the_peg(capsys):
    assert main(["plan", "PegInsertionSide-v1", "--json"]) == 0
    out = capsys.readouterr()
    plan = json.loads(out.out)
    assert {"task", "instruction", "provenance", "primitives"} <= plan.keys()
    assert plan["provenance"]["source"] == "reference"
    pick, transport = plan["primitives"]
    assert pick["name"] == "pick" and len(pick["alternatives"]) == 2
    assert transport["mode"] == "INSERT"
    assert "LLM calls: 0" in out.err


def test_table_one_lists_every_task_with_its_alternatives(capsys):
    assert main(["plan", "--all", "--table", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    peg = [r for r in rows if r["task"] == "PegInsertionSide-v1"]
    assert [(r["primitive"], len(r["alternatives"])) for r in peg] == [
        ("pick(Peg)", 2),
        ("transport(Peg, Hole, mode=INSERT)", 1),
    ]
    assert {"PickCube-v1", "StackCube-v1", "TakeLidOffSaucepan-v1"} <= {r["task"] for r in rows}
    assert main(["plan", "--all", "--table"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("task") and "b) grasp the peg from above close to its end" in text


@pytest.mark.parametrize(
    ("argv", "words"),
    [([], "a task id or --all"), (["PickCube-v1", "--all"], "not both"),
     (["--all", "--out", "x.json"], "--all goes without")],
)  # fmt: skip
def test_plan_all_refuses_impossible_combinations(argv, words, capsys):
    assert main(["plan", *argv]) == 2
    assert words in capsys.readouterr().err


def test_readable_output(capsys):
    assert main(["plan", "StackCube-v1"]) == 0
    out = capsys.readouterr().out
    assert "1. pick(CubeA)" in out and "2. transport(CubeA, CubeB, mode=PLACE)" in out
    assert "CubeA.bottom -> CubeB.top" in out and "LLM calls: 0 (cache hits: 0" in out


def test_out_writes_the_plan_file(tmp_path, capsys):
    out_file = tmp_path / "sub" / "plan.json"
    assert main(["plan", "PickCube-v1", "--out", str(out_file)]) == 0
    assert out_file.read_text() == shipped_plan_path("PickCube-v1").read_text()
    assert main(["plan", "PickCube-v1", "--plan", str(out_file), "--json"]) == 0


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("lgrl plan: error:") and "\n" not in err, err
    return err


def test_unknown_task(capsys):
    assert main(["plan", "NoSuchTask-v9"]) == 2
    assert "unknown task 'NoSuchTask-v9'" in one_line_error(capsys)


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ("{oops", "is not JSON"),
        ('{"task": "PickCube-v1"}', "is not a valid plan"),
        (('"Goal.centroid"', '"Goal.top"'), "no keypoint"),
        (('"offset": 0.0', '"offset": NaN'), "offset: Input should be a finite number"),
    ],
)
def test_malformed_plan_file(tmp_path, capsys, content, words):
    if isinstance(content, tuple):  # the shipped plan with one field changed
        content = shipped_plan_path("PickCube-v1").read_text().replace(*content)
    path = tmp_path / "bad.json"
    path.write_text(content)
    assert main(["plan", "PickCube-v1", "--plan", str(path)]) == 2
    assert words in one_line_error(capsys)


def test_unwritable_out_fails_with_one_line(tmp_path, capsys):
    assert main(["plan", "PickCube-v1", "--out", str(tmp_path)]) == 2  # a folder
    message = one_line_error(capsys)
    assert "is a folder; give a file path" in message and str(tmp_path) in message
    blocked = tmp_path / "a_file"
    blocked.write_text("")
    assert main(["plan", "PickCube-v1", "--out", str(blocked / "plan.json")]) == 2  # under a file
    assert f"{blocked} is a file" in one_line_error(capsys)


def test_a_cache_root_that_is_a_file_is_one_line_before_any_call(env, monkeypatch, capsys):
    """One root holds every cache (lgrl.caches): the LLM answers under ``llm``, the task
    listing under ``tasks``; a root that cannot be a folder is named before the LLM is asked."""
    from lgrl.envs.catalog import task_entries
    from lgrl.llm import default_cache_dir

    root = env / "cache"
    assert default_cache_dir() == root / "llm"
    task_entries([])
    assert any((root / "tasks").glob("*.json"))
    a_file = env / "not_a_folder"
    a_file.write_text("")
    monkeypatch.setenv("LGRL_CACHE_DIR", str(a_file))
    argv = ["plan", "PickCube-v1", "--llm", "openai", "--base-url", "http://127.0.0.1:9/v1"]
    assert main(argv) == 2
    message = one_line_error(capsys)  # the whole of stderr: no request was tried
    assert f"{a_file} is a file; set LGRL_CACHE_DIR (or --cache-dir) to a folder" in message


def test_plan_of_another_task_is_rejected(capsys):
    path = str(shipped_plan_path("PickCube-v1"))
    assert main(["plan", "StackCube-v1", "--plan", path]) == 2
    assert "was made for task 'PickCube-v1', not 'StackCube-v1'" in one_line_error(capsys)


def test_missing_key_names_both_variables(monkeypatch, capsys):
    monkeypatch.delenv("LGRL_LLM_API_KEY", raising=False)
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    assert (
        main(["plan", "PickCube-v1", "--llm", "openai", "--base-url", "http://127.0.0.1:9/v1"]) == 2
    )
    err = one_line_error(capsys)
    assert "LGRL_LLM_API_KEY" in err and "OPENAI_API_KEY" in err


def test_local_llm_with_a_missing_model_file_is_one_line(tmp_path, capsys):
    missing = str(tmp_path / "absent.gguf")
    assert main(["plan", "PickCube-v1", "--llm", "local", "--model", missing]) == 2
    assert f"no model file {missing}; give --model FILE.gguf" in one_line_error(capsys)


def test_llm_run_then_cache_then_offline_replay(env, monkeypatch, capsys, caplog):
    caplog.set_level(logging.DEBUG)
    reference = load_plan("PegInsertionSide-v1")
    out_file = env / "made.json"
    with FakeLLMServer(ScriptedPlanners(reference)) as server:
        args = [
            "plan",
            "PegInsertionSide-v1",
            "--llm",
            "openai",
            "--base-url",
            server.base_url,
            "--model",
            "fake-model",
        ]
        assert main([*args, "--json", "--out", str(out_file)]) == 0
        first = capsys.readouterr()
        assert main(args) == 0
        second = capsys.readouterr()
    assert server.count == 6
    # The fake server takes OpenAI's structured-output form; the summary names it.
    # The fake server reports 1 + 1 tokens an answer and takes OpenAI's structured-output form.
    assert "LLM calls: 6 (cache hits: 0, sent: 6); tokens: 6 in, 6 out;" in first.err
    assert "s waiting for answers; structured output: json_schema" in first.err
    assert "LLM calls: 6 (cache hits: 6, sent: 0)" in second.out
    made = json.loads(first.out)
    assert made["provenance"]["source"] == "llm" and made["provenance"]["model"] == "fake-model"
    assert made["primitives"] == reference.to_json_dict()["primitives"]
    assert json.loads(out_file.read_text()) == made

    # Offline: no server, no key; the cache alone answers, and a different model misses.
    monkeypatch.delenv("LGRL_LLM_API_KEY")
    offline = ["plan", "PegInsertionSide-v1", "--llm", "openai", "--cache", "replay"]
    assert main([*offline, "--model", "fake-model"]) == 0
    assert "cache hits: 6" in capsys.readouterr().out
    assert main([*offline, "--model", "other-model"]) == 2
    assert "replay mode: no cached answer" in one_line_error(capsys)

    cache_files = [p.read_text() for p in (env / "cache").rglob("*") if p.is_file()]
    assert len(cache_files) == 6
    for text in [first.out, first.err, second.out, caplog.text, out_file.read_text(), *cache_files]:
        assert KEY not in text


@pytest.mark.parametrize(
    "reply",
    [
        Reply(body=b"<html><body>It works!</body></html>", content_type="text/html"),
        Reply(raw=b"\xff\xfe garbage\r\n\r\n"),
    ],
    ids=["html", "not-http"],
)
def test_garbage_server_fails_fast_and_clearly(env, reply):
    with FakeLLMServer([reply]) as server:
        start = time.monotonic()
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "lgrl.cli.main",
                "plan",
                "PickCube-v1",
                "--llm",
                "openai",
                "--base-url",
                server.base_url,
                "--cache",
                "off",
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        elapsed = time.monotonic() - start
    assert proc.returncode != 0 and elapsed < 60
    err = proc.stderr.strip().splitlines()
    assert err[-1].startswith("lgrl plan: error: ") and (
        "chat completion" in err[-1] or "connection error" in err[-1]
    )
    assert KEY not in proc.stdout + proc.stderr
