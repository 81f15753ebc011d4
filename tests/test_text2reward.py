"""Text2Reward: the environment abstraction, the sandboxed reward, the shipped rewards on real
rollouts, the LLM path against the fake server, and ``lgrl reward``."""

from __future__ import annotations

import ast
import json
import re

import numpy as np
import pytest
import torch

from lgrl.cli.main import build_parser, main
from lgrl.envs.adapters import PickCubeAdapter
from lgrl.envs.registry import get_adapter, task_ids
from lgrl.llm import CachedChat, CacheMode, DiskCache, OpenAIChatBackend, RetryPolicy
from lgrl.planning import load_plan
from lgrl.registration import DuplicateRegistrationError
from lgrl.sandbox import SandboxError
from lgrl.text2reward import (
    EnvAbstraction,
    RewardFileError,
    RewardFunction,
    RewardGenerationError,
    RewardGenerator,
    describe,
    load_reward,
)
from lgrl.text2reward.answer import NoCodeError, extract_code
from lgrl.text2reward.store import shipped_reward_path
from lgrl.text2reward.task_notes import RewardNotes, register_reward_notes
from lgrl.text2reward.trial import synthetic_state
from lgrl.train.evaluate import make_eval_env
from llm_server import FakeLLMServer, Reply

SHIPPED = ("PickCube-v1", "StackCube-v1", "PegInsertionSide-v1")
KEY = "sk-text2reward-secret-9"
_SHAPE = re.compile(r"#\s*\(N((?:,\s*\d+)*),?\)")

GOOD_CODE = """import numpy as np


def compute_dense_reward(env, action):
    d = np.linalg.norm(env.cube.position - env.robot.tcp_position, axis=-1)
    return 1.0 - np.tanh(5.0 * d) + env.cube.is_grasped
"""
GOOD = f"Here is a staged reward.\n\n```python\n{GOOD_CODE}```\n\nIt rewards reaching first."
IMPORTS_OS = "```python\nimport os\n\n\ndef compute_dense_reward(env, action):\n    return 0\n```"
NO_SUCH_FIELD = (
    "```python\ndef compute_dense_reward(env, action):\n    return env.cube.velocity[:, 0]\n```"
)


def described_classes(text: str) -> dict[str, dict[str, tuple[int, ...] | str]]:
    """Class -> attribute -> per-env shape read from its comment (Env's attributes: class names)."""
    lines = text.splitlines()
    out: dict[str, dict[str, tuple[int, ...] | str]] = {}
    for node in ast.parse(text).body:
        if not isinstance(node, ast.ClassDef):
            continue
        attrs: dict[str, tuple[int, ...] | str] = {}
        for item in node.body:
            if isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                if node.name == "Env":
                    attrs[item.target.id] = ast.unparse(item.annotation)
                    continue
                match = _SHAPE.search(lines[item.lineno - 1])
                assert match, f"no (N, ...) shape in the comment of {node.name}.{item.target.id}"
                attrs[item.target.id] = tuple(int(d) for d in re.findall(r"\d+", match[1]))
        out[node.name] = attrs
    return out


@pytest.mark.parametrize("task", task_ids())
def test_description_and_state_have_the_same_fields(task):
    abstraction = EnvAbstraction(get_adapter(task))
    classes = described_classes(describe(abstraction))
    state = abstraction.state(synthetic_state(abstraction.adapter, num_envs=3))
    groups = classes.pop("Env")
    assert list(groups) == list(state)
    for attribute, class_name in groups.items():
        described = classes[class_name]
        assert list(described) == list(state[attribute])
        for name, shape in described.items():
            value = state[attribute][name]
            assert value.dtype == np.float32 and value.shape == (3, *shape), (attribute, name)
    assert "success" not in {name for group in state.values() for name in group}


def test_a_tasks_notes_hide_fields_describe_them_and_state_success():
    class Hiding(PickCubeAdapter):
        task_id = "HidingPickCube-v1"

    register_reward_notes(
        Hiding.task_id,
        RewardNotes(
            hidden_fields=("cube_half_size",),
            field_notes={"goal_pos": "m, where the cube goes"},
            success_condition="the cube's centre is within 2.5 cm of the goal and the arm is "
            "still.",
        ),
    )
    with pytest.raises(DuplicateRegistrationError, match="replace=True"):
        register_reward_notes(Hiding.task_id, RewardNotes())
    abstraction = EnvAbstraction(Hiding())
    text = describe(abstraction)
    assert (
        "cube_half_size" not in text and "goal_pos: Array  # (N, 3) m, where the cube goes" in text
    )
    assert "Success: the cube's centre is within 2.5 cm" in text
    state = abstraction.state(synthetic_state(abstraction.adapter, 2))
    assert list(state["task"]) == ["goal_pos"]


def test_reward_reads_the_state_by_attribute_and_returns_a_float32_tensor():
    abstraction = EnvAbstraction(get_adapter("PickCube-v1"))
    state = synthetic_state(abstraction.adapter, num_envs=5)
    action = torch.zeros(5, 7)
    with RewardFunction(GOOD_CODE, abstraction) as reward:
        value = reward(state, action)
    tcp, cube = state.tcp_pose[:, :3], state.object_pose("Cube")[:, :3]
    expected = 1.0 - torch.tanh(5.0 * (cube - tcp).norm(dim=-1)) + state["grasped/Cube"][:, 0]
    assert value.dtype == torch.float32 and value.shape == (5,)
    torch.testing.assert_close(value, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ("return env.robot.gripper_opening * np.nan", "returned NaN for 4 of 4 env(s)"),
        ("return np.log(env.robot.gripper_opening * 0.0)", "returned inf"),
        ("return np.zeros(3)", "shape (3,); expected (4,)"),
        ("return np.zeros((4, 1))", "shape (4, 1); expected (4,)"),
        ("return 1.0", "one number"),
        ("return env.robot.tcp_position[:, 0] > 0", None),  # booleans are real numbers: accepted
        ("return np.ones(4) * 1e300", "values beyond float32's range (e.g. 1e+300)"),
    ],
    ids=["nan", "inf", "short", "column", "scalar", "bool", "beyond-float32"],
)
def test_bad_results_are_one_line_errors(body, words):
    source = f"import numpy as np\n\n\ndef compute_dense_reward(env, action):\n    {body}\n"
    abstraction = EnvAbstraction(get_adapter("PickCube-v1"))
    state = synthetic_state(abstraction.adapter, num_envs=4)
    with RewardFunction(source, abstraction) as reward:
        if words is None:
            assert reward(state, torch.zeros(4, 7)).dtype == torch.float32
            return
        with pytest.raises(SandboxError) as info:
            reward(state, torch.zeros(4, 7))
    assert words in str(info.value) and "\n" not in str(info.value)


def test_the_signature_is_checked_before_any_process_starts():
    abstraction = EnvAbstraction(get_adapter("PickCube-v1"))
    with pytest.raises(SandboxError, match=r"exactly the parameters \(env, action\), not \(obs"):
        RewardFunction("def compute_dense_reward(obs, action):\n    return 0\n", abstraction)


@pytest.mark.parametrize("task", SHIPPED)
def test_shipped_reward_is_finite_on_a_rollout_and_rises_with_a_lift(task):
    """The LLM-only base policy picks the object up: the reward of the first state where the held
    object is 3 cm above its start beats that of the first state by a stage's worth."""
    code = load_reward(task)
    assert "NOT model output" in code.source and "lgrl developers" in code.source
    adapter = get_adapter(task)
    profile = adapter.profile()
    obj = adapter.graspable[0]
    env = make_eval_env(task, load_plan(task), profile.episode_steps, profile.residual, None)
    with env, RewardFunction(code.source, EnvAbstraction(adapter)) as reward:
        _, state = env.reset(seed=0)
        zero = torch.zeros(1, env.action_dim)
        start_z = float(state.object_pose(obj)[0, 2])
        rewards = [reward(state, zero)]
        for _ in range(profile.episode_steps):
            out = env.step(zero)
            state = out.final_state
            rewards.append(reward(state, zero))
            lifted = float(state.object_pose(obj)[0, 2]) > start_z + 0.03
            if (lifted and bool(state.is_grasped(obj)[0])) or bool(out.done[0]):
                break
    assert lifted, f"the base policy did not lift {obj} in {len(rewards) - 1} steps"
    assert all(r.shape == (1,) and torch.isfinite(r).all() for r in rewards)
    assert float(rewards[-1][0]) > float(rewards[0][0]) + 1.0


def test_load_reward_errors_name_the_fix(tmp_path):
    with pytest.raises(RewardFileError) as info:
        load_reward("OpenDrawer-v1")
    message = str(info.value)
    assert "no shipped reward for task 'OpenDrawer-v1'" in message and "PickCube-v1" in message
    assert "load_reward(task, path)" in message and "--out FILE" in message
    with pytest.raises(RewardFileError, match="does not exist"):
        load_reward("PickCube-v1", tmp_path / "missing.py")
    mine = tmp_path / "mine.py"
    mine.write_text(GOOD_CODE)
    assert load_reward("OpenDrawer-v1", mine).source == GOOD_CODE


def test_code_is_found_in_fences_or_bare_and_its_absence_named():
    assert extract_code(GOOD) == GOOD_CODE
    assert extract_code(GOOD_CODE) == GOOD_CODE
    with pytest.raises(NoCodeError, match="1 code block"):
        extract_code("```json\n{}\n```")


def generator_for(server, cache_dir=None, mode=CacheMode.OFF) -> RewardGenerator:
    backend = OpenAIChatBackend(api_key=KEY, base_url=server.base_url, retry=RetryPolicy(0))
    cache = DiskCache(cache_dir) if cache_dir else None
    return RewardGenerator(CachedChat(backend, cache, mode), model="fake-model")


def test_good_answer_is_accepted_and_cached(tmp_path):
    abstraction = EnvAbstraction(get_adapter("PickCube-v1"))
    with FakeLLMServer([GOOD]) as server:
        first = generator_for(server, tmp_path, CacheMode.USE).generate(abstraction)
        again = generator_for(server, tmp_path, CacheMode.USE)
        second = again.generate(abstraction)
    assert server.count == 1 and (again.chat.stats.calls, again.chat.stats.hits) == (1, 1)
    assert first.source == second.source == GOOD_CODE and first.attempts == 1
    prompt = server.requests[0].first_user_message()
    assert abstraction.adapter.instruction in prompt and "class Cube:" in prompt
    assert "Import only math, numpy, torch" in prompt
    text = first.file_text()
    assert text.startswith("# Text2Reward zero-shot reward for PickCube-v1: MODEL OUTPUT")
    assert all(KEY not in p.read_text() for p in tmp_path.rglob("*.json"))


@pytest.mark.parametrize(
    ("bad", "words"),
    [
        (IMPORTS_OS, "line 1: import of 'os' is not allowed"),
        (NO_SUCH_FIELD, "has no field 'velocity'"),  # found by the trial run, not statically
    ],
    ids=["refused", "run-time"],
)
def test_bad_answer_is_reasked_with_the_problem(bad, words):
    with FakeLLMServer([bad, GOOD]) as server:
        result = generator_for(server).generate(EnvAbstraction(get_adapter("PickCube-v1")))
    assert server.count == 2 and result.attempts == 2 and result.source == GOOD_CODE
    follow_up = server.requests[1].messages
    assert follow_up[-2] == {"role": "assistant", "content": bad}
    assert "could not be used" in follow_up[-1]["content"] and words in follow_up[-1]["content"]


def test_answer_refused_every_time_fails_with_one_line():
    with FakeLLMServer([IMPORTS_OS]) as server, pytest.raises(RewardGenerationError) as info:
        generator_for(server).generate(EnvAbstraction(get_adapter("StackCube-v1")))
    assert server.count == 3
    message = str(info.value)
    assert "StackCube-v1" in message and "3 attempt(s)" in message and "'os'" in message
    assert "\n" not in message


def test_a_deadline_ends_the_generation_in_one_line_with_the_last_problem(
    tmp_path, monkeypatch, capsys
):
    """``lgrl reward generate --deadline``: a slow server that keeps giving refused code is cut
    off at the deadline, long before the attempts run out, and the line keeps the last problem."""
    monkeypatch.setenv("LGRL_LLM_API_KEY", KEY)
    # In-process, the clock starts when main() is called, not when pytest imported the CLI; the
    # client is imported first, so the deadline's time goes to the server's answers.
    monkeypatch.setattr("lgrl.cli.main._first_call", False)
    import openai  # noqa: F401

    first, then_hang = Reply(IMPORTS_OS), Reply(IMPORTS_OS, delay_s=30.0)
    with FakeLLMServer(lambda request: then_hang if server.count > 1 else first) as server:
        argv = ["reward", "generate", "PickCube-v1", "--llm", "openai", "--base-url"]
        argv += [server.base_url, "--model", "fake", "--cache", "off", "--deadline", "3"]
        assert main(argv) == 2
    assert server.count == 2  # not 3 attempts: the second answer would have come after 30 s
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the reward's generation ran past its deadline of 3 s" in err[0]
    assert "'os'" in err[0]
    assert main(["reward", "generate", "PickCube-v1", "--deadline", "5"]) == 2
    assert "--deadline goes with --llm openai or local" in capsys.readouterr().err
    with pytest.raises(ValueError, match="a deadline must be > 0 s"):
        offline = CachedChat(None, DiskCache(tmp_path), CacheMode.REPLAY)
        RewardGenerator(offline, model="m", deadline_s=0.0)


def test_cli_check_refuses_a_file_that_opens_files(tmp_path, capsys):
    bad = tmp_path / "bad.py"
    bad.write_text("def compute_dense_reward(env, action):\n    return open('x').read()\n")
    assert main(["reward", "check", "PickCube-v1", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "line 2: name 'open' is not allowed" in err[0]


def test_cli_check_prints_statistics_of_a_shipped_reward(capsys):
    path = str(shipped_reward_path("StackCube-v1"))
    argv = ["reward", "check", "StackCube-v1", path, "--episodes", "1", "--max-steps", "8"]
    assert main([*argv, "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["steps"] == 8 and stats["episodes"] == 1 and stats["finite_fraction"] == 1.0
    assert stats["min"] <= stats["mean"] <= stats["max"] and stats["call_ms_mean"] > 0


def test_cli_generate_writes_a_model_output_file(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("LGRL_LLM_API_KEY", KEY)
    out = tmp_path / "reward.py"
    with FakeLLMServer([GOOD]) as server:
        argv = ["reward", "generate", "PickCube-v1", "--llm", "openai"]
        argv += ["--base-url", server.base_url, "--model", "fake", "--cache", "off"]
        assert main([*argv, "--out", str(out)]) == 0
    text = out.read_text()
    assert "MODEL OUTPUT, written by fake" in text and text.endswith(GOOD_CODE)
    assert "LLM calls: 1" in capsys.readouterr().err
    monkeypatch.delenv("LGRL_LLM_API_KEY")
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    assert main(["reward", "generate", "PickCube-v1", "--llm", "openai"]) == 2
    assert "no API key" in capsys.readouterr().err


def test_cli_task_module_is_kept_before_or_after_the_action():
    parser = build_parser()
    before = parser.parse_args(["reward", "--task-module", "a.py", "check", "T", "f.py"])
    after = parser.parse_args(["reward", "show", "T", "--task-module", "b.py"])
    assert (before.task_module, after.task_module) == (["a.py"], ["b.py"])
    assert before.file.name == "f.py"
