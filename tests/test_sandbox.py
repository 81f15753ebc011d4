"""The sandbox for LLM-written code: refusals name why, limits stop runaway code, the owner survives.

Static refusals need no process. Runtime tests share one child per module-scoped handle (a start
costs about 0.3-0.6 s, with torch 1.5-3 s), so the same handle is shown to keep working after each
failure; every limit is small (1 s of CPU, 256 MB) to keep the file fast.
"""

from __future__ import annotations

import json
import multiprocessing
import re
import textwrap
from collections.abc import Iterator

import numpy as np
import pytest
import torch

from lgrl.errors import LgrlError
from lgrl.sandbox import SandboxedFunction, SandboxError, SandboxLimits, check_source
from lgrl.sandbox.codec import CodecError, decode, encode
from lgrl.sandbox.namespace import AttrNamespace

LIMITS = SandboxLimits(cpu_seconds=1.0, memory_mb=256, call_timeout_s=60.0)  # slack for a loaded CI


def reward_source(body: str, header: str = "import numpy as np\n") -> str:
    """``header`` then ``def compute_dense_reward(x):`` with ``body`` (line numbers count from 1)."""
    return (
        header + "def compute_dense_reward(x):\n" + textwrap.indent(textwrap.dedent(body), "    ")
    )


def line_of(source: str, marker: str) -> int:
    """The 1-based line of ``source`` that holds ``marker``."""
    return next(i for i, line in enumerate(source.splitlines(), 1) if marker in line)


def refusal(source: str) -> SandboxError:
    with pytest.raises(SandboxError) as info:
        check_source(source)
    err = info.value
    assert err.reason == "refused"
    assert "\n" not in str(err)
    return err


# --- static check: refused before any process starts -------------------------------------------

REFUSED = [
    # (source, expected line, pattern the message must contain)
    (
        "import os\n" + reward_source("return 1.0", header=""),
        1,
        r"import of 'os' is not allowed \(only math, numpy, torch\)",
    ),
    (
        "from os import path\n" + reward_source("return 1.0", header=""),
        1,
        r"import from 'os' is not allowed",
    ),
    (
        "import numpy.ctypeslib\n" + reward_source("return 1.0", header=""),
        1,
        r"import of 'numpy.ctypeslib' is not allowed \(importable modules: math, numpy, numpy.linalg",
    ),
    (
        "import torch.utils\n" + reward_source("return 1.0", header=""),
        1,
        r"import of 'torch.utils' is not allowed",
    ),
    (
        "from numpy import load\n" + reward_source("return 1.0", header=""),
        1,
        r"'numpy.load' is not allowed",
    ),
    (
        "from numpy import *\n" + reward_source("return 1.0", header=""),
        1,
        r"'from numpy import \*' is not allowed",
    ),
    (
        "from . import helpers\n" + reward_source("return 1.0", header=""),
        1,
        r"relative imports are not allowed",
    ),
    (
        reward_source("return open('/etc/passwd').read()"),
        3,
        r"name 'open' is not allowed \(builtins available: abs, all",
    ),
    (
        reward_source("return __import__('os')"),
        3,
        r"name '__import__' is not allowed \(dunder/private names are refused\)",
    ),
    (
        reward_source("return ().__class__.__subclasses__()"),
        3,
        r"attribute '__(sub)?class(es)?__' is not allowed \(dunder/private attributes are refused\)",
    ),
    (reward_source("return eval('1+1')"), 3, r"name 'eval' is not allowed"),
    (reward_source("return exec('x = 1')"), 3, r"name 'exec' is not allowed"),
    (
        reward_source("return getattr(np, 'lo' + 'ad')('x.npy')"),
        3,
        r"name 'getattr' is not allowed",
    ),
    (reward_source("return type(x)"), 3, r"name 'type' is not allowed"),
    (reward_source("print(x)\nreturn 1.0"), 3, r"name 'print' is not allowed"),
    (
        reward_source("return x._foo"),
        3,
        r"attribute '_foo' is not allowed \(dunder/private attributes are refused\)",
    ),
    (reward_source("return f'{x.__class__}'"), 3, r"attribute '__class__' is not allowed"),
    (reward_source("_cache = 1\nreturn 1.0"), 3, r"name '_cache' is not allowed"),
    (
        reward_source("return np.load('x.npy')"),
        3,
        r"'np.load' is not allowed \(only the numeric functions and constants of numpy",
    ),
    (reward_source("np.save('x.npy', x)\nreturn 1.0"), 3, r"'np.save' is not allowed"),
    (reward_source("return np.fromfile('/etc/passwd')"), 3, r"'np.fromfile' is not allowed"),
    (reward_source("return np.memmap('x', mode='w+')"), 3, r"'np.memmap' is not allowed"),
    (reward_source("return np.ctypeslib.as_array(x)"), 3, r"'np.ctypeslib' is not allowed"),
    (reward_source("return np.linalg.lapack_lite"), 3, r"'np.linalg.lapack_lite' is not allowed"),
    (
        reward_source("return torch.load('x.pt')", header="import torch\n"),
        3,
        r"'torch.load' is not allowed",
    ),
    (
        reward_source("torch.save(x, 'x.pt')\nreturn 1.0", header="import torch\n"),
        3,
        r"'torch.save' is not allowed",
    ),
    (
        reward_source("return torch.hub.load('a', 'b')", header="import torch\n"),
        3,
        r"'torch.hub' is not allowed",
    ),
    (
        reward_source("return torch.ops.aten.add(x, x)", header="import torch\n"),
        3,
        r"'torch.ops' is not allowed",
    ),
    (
        reward_source("return torch.utils.data", header="import torch\n"),
        3,
        r"'torch.utils' is not allowed",
    ),
    (
        reward_source("return torch.Tensor.tolist(x)", header="import torch\n"),
        3,
        r"'torch.Tensor.tolist' is not allowed \(attributes of torch.Tensor",
    ),
    (
        reward_source("return np.sum(x)", header=""),
        2,
        r"'np' is used but not imported \(add 'import numpy as np' at the top\)",
    ),
    (
        reward_source("np = 3\nreturn np"),
        3,
        r"name 'np' is bound by an import; choose another name",
    ),
    (reward_source("x.y = 1\nreturn 1.0"), 3, r"assignment to attribute 'y' is not allowed"),
    (reward_source("class A:\n    pass\nreturn 1.0"), 3, r"class definitions are not allowed"),
    (
        reward_source("try:\n    y = 1\nexcept Exception:\n    y = 2\nreturn y"),
        3,
        r"try/except is not allowed",
    ),
    (reward_source("with x:\n    pass\nreturn 1.0"), 3, r"with statements are not allowed"),
    (reward_source("global y\nreturn 1.0"), 3, r"global statements are not allowed"),
    (reward_source("yield 1.0"), 3, r"yield \(generators\) is not allowed"),
    (reward_source("raise ValueError('no')"), 3, r"raise is not allowed"),
    (
        reward_source("match x:\n    case 1:\n        pass\nreturn 1.0"),
        3,
        r"match statements are not allowed",
    ),
    ("async def compute_dense_reward(x):\n    return 1.0\n", 1, r"async functions are not allowed"),
    ("@abs\ndef compute_dense_reward(x):\n    return 1.0\n", 2, r"decorators are not allowed"),
    (reward_source("return x +"), 3, r"syntax error"),
]


@pytest.mark.parametrize(("source", "line", "pattern"), REFUSED, ids=[r[2][:40] for r in REFUSED])
def test_static_check_refuses_with_line_and_reason(source: str, line: int, pattern: str) -> None:
    err = refusal(source)
    assert err.line == line
    assert str(err).startswith(f"reward code line {line}: ")
    assert re.search(pattern, str(err)), str(err)


def test_refusal_is_an_lgrl_error_and_counts_further_problems() -> None:
    err = refusal(reward_source("return eval(open('f').read())", header="import os\n"))
    assert isinstance(err, LgrlError)
    assert str(err).startswith("reward code line 1: import of 'os'")
    assert "2 more problem(s) after it" in str(err)


def test_missing_entry_and_label_are_named() -> None:
    with pytest.raises(SandboxError, match=r"^policy code defines no top-level function 'act'"):
        check_source("def other(x):\n    return x\n", entry="act", label="policy code")


def test_oversized_and_absurdly_nested_sources_are_refused_without_crashing() -> None:
    assert "characters long" in str(refusal("x = 1\n" * 30_000))
    deep = reward_source("return x" + ".a" * 40_000)
    assert "reward code" in str(refusal(deep))


def test_allowed_code_passes_and_reports_its_modules() -> None:
    source = reward_source(
        """
        from math import sqrt
        import torch.nn.functional as F
        from numpy.linalg import norm
        scale = lambda v: v * 2.0
        parts = [scale(v) for v in (1.0, 2.0) if v > 0]
        d = {"a": np.float32(1), "b": torch.pi}
        if (n := len(parts)) > 1 and not any(p < 0 for p in parts):
            total = sum(parts) / n + sqrt(4.0) + norm(np.ones(3)) + F.relu(torch.ones(1)).item()
        else:
            total = 0.0
        for i in range(2):
            total += i ** 2 % 3 // 1
        del d["a"]
        assert total > 0, f"got {total:.2f}"
        return total
        """,
        header="import numpy as np\nimport torch\n",
    )
    checked = check_source(source)
    assert checked.modules == frozenset({"math", "numpy", "torch"})
    assert checked.uses_torch


def test_refused_code_starts_no_process() -> None:
    before = set(multiprocessing.active_children())
    with pytest.raises(SandboxError, match="import of 'os'"):
        SandboxedFunction("import os\n" + reward_source("return 1.0", header=""))
    assert set(multiprocessing.active_children()) == before


# --- runtime: limits, run-time refusals, errors; the same handle keeps working ------------------

CASES = """
import numpy as np

def compute_dense_reward(case, x):
    if case == "loop":
        while True:
            pass
    if case == "native_loop":
        return sum(range(10**13))
    if case == "numpy_gib":
        return float(np.ones(2**27)[0])
    if case == "numpy_huge":
        return float(np.ones(10**11)[0])
    if case == "numpy_arange":
        return float(np.arange(10**12).sum())
    if case == "list_huge":
        return len([0] * 10**9)
    if case == "divide":
        return 1 / 0
    if case == "tofile":
        x.tofile("/tmp/lgrl-sandbox-test")
    if case == "format":
        return "{0.__class__}".format(x)
    if case == "ctypes":
        return x.ctypes
    if case == "dtype_type":
        return x.dtype.type
    return np.sum(x * 2.0)
"""


@pytest.fixture(scope="module")
def cases() -> Iterator[SandboxedFunction]:
    with SandboxedFunction(CASES, limits=LIMITS) as fn:
        yield fn


def assert_still_works(fn: SandboxedFunction) -> None:
    assert fn(case="ok", x=np.arange(3.0)) == pytest.approx(6.0)


def test_plain_call_and_startup_time(cases: SandboxedFunction) -> None:
    assert cases(case="ok", x=np.arange(4.0)) == pytest.approx(12.0)
    assert cases.startup_s is not None and 0.0 < cases.startup_s < 30.0


def test_cpu_limit_stops_an_infinite_loop_and_the_child_survives(cases: SandboxedFunction) -> None:
    cases.start()
    starts = cases.starts
    with pytest.raises(SandboxError) as info:
        cases(case="loop", x=0.0)
    assert info.value.reason == "cpu"
    loop = line_of(CASES, "while True")
    assert str(info.value) in {
        f"reward code exceeded its CPU-time limit of 1.0 s (stopped at line {n})"
        for n in (loop, loop + 1)
    }
    assert_still_works(cases)
    assert cases.starts == starts  # stopped inside the interpreter: no restart needed


def test_cpu_limit_stops_a_long_native_call_and_the_child_is_replaced(
    cases: SandboxedFunction,
) -> None:
    cases.start()
    starts = cases.starts
    with pytest.raises(SandboxError, match=r"exceeded its CPU-time limit of 1.0 s") as info:
        cases(case="native_loop", x=0.0)  # one C call: only RLIMIT_CPU can stop it
    assert info.value.reason == "cpu"
    assert_still_works(cases)
    assert cases.starts == starts + 1


@pytest.mark.parametrize("case", ["numpy_gib", "numpy_huge", "numpy_arange", "list_huge"])
def test_memory_limit_stops_huge_allocations(cases: SandboxedFunction, case: str) -> None:
    with pytest.raises(
        SandboxError, match=r"^reward code exceeded its memory limit of 256 MB"
    ) as info:
        cases(case=case, x=0.0)
    assert info.value.reason == "memory"
    assert info.value.line is not None
    assert_still_works(cases)


@pytest.mark.parametrize(
    ("case", "marker", "pattern"),
    [
        (
            "tofile",
            "x.tofile",
            r"attribute 'tofile' of ndarray values is not allowed \(allowed: T, all",
        ),
        ("format", ".format(x)", r"attribute 'format' of str values is not allowed"),
        ("ctypes", "x.ctypes", r"attribute 'ctypes' of ndarray values is not allowed"),
        (
            "dtype_type",
            "x.dtype.type",
            r"attribute 'type' of \w+ values is not allowed \(\w+ values have no allowed attributes\)",
        ),
    ],
)
def test_attributes_of_values_are_checked_at_run_time(
    cases: SandboxedFunction, case: str, marker: str, pattern: str
) -> None:
    with pytest.raises(SandboxError) as info:
        cases(case=case, x=np.arange(3.0))
    assert info.value.reason == "refused"
    assert str(info.value).startswith(f"reward code line {line_of(CASES, marker)}: ")
    assert re.search(pattern, str(info.value)), str(info.value)
    assert_still_works(cases)


def test_exceptions_name_type_message_and_line(cases: SandboxedFunction) -> None:
    with pytest.raises(SandboxError) as info:
        cases(case="divide", x=0.0)
    line = line_of(CASES, "1 / 0")
    assert str(info.value) == f"reward code line {line}: ZeroDivisionError: division by zero"
    assert info.value.reason == "exception"
    with pytest.raises(
        SandboxError, match=r"TypeError: compute_dense_reward\(\) got an unexpected"
    ):
        cases(case="ok", x=1.0, y=2.0)
    assert_still_works(cases)


def test_unsendable_arguments_are_refused_in_the_parent(cases: SandboxedFunction) -> None:
    with pytest.raises(SandboxError, match=r"a value of type function cannot be sent") as info:
        cases(case="ok", x=lambda: 1.0)
    assert info.value.reason == "input"
    with pytest.raises(SandboxError, match=r"dtype object cannot be sent"):
        cases(case="ok", x=np.array([None]))
    assert_still_works(cases)


def test_wall_clock_limit_is_the_parents_backstop() -> None:
    limits = SandboxLimits(cpu_seconds=30.0, memory_mb=256, call_timeout_s=0.5)
    with SandboxedFunction(CASES, limits=limits) as fn:
        fn.start()
        with pytest.raises(SandboxError) as info:
            fn(case="loop", x=0.0)
        assert info.value.reason == "wall_clock"
        assert str(info.value).startswith(
            "reward code exceeded its wall-clock limit of 0.5 s per call"
        )
        assert_still_works(fn)
        assert fn.starts == 2


def test_errors_at_the_top_level_are_reported_at_start() -> None:
    fn = SandboxedFunction(
        "import math\nscale = 1 / 0\n" + reward_source("return scale", header="")
    )
    with pytest.raises(SandboxError, match=r"^reward code line 2: ZeroDivisionError"):
        fn.start()
    fn.close()


def test_closed_handles_refuse_calls() -> None:
    with SandboxedFunction(reward_source("return np.sum(x)"), limits=LIMITS) as fn:
        assert fn(x=np.ones(2)) == pytest.approx(2.0)
    with pytest.raises(SandboxError, match="closed") as info:
        fn(x=np.ones(2))
    assert info.value.reason == "closed"


# --- runtime: a realistic dense reward with numpy and torch, state as a nested dict -------------

TORCH_REWARD = """
import math
import numpy as np
import torch
from torch.linalg import norm

def compute_dense_reward(obs, action, allocate=False):
    if allocate:
        torch.ones(2**28)
    tcp = obs.tcp.position
    cube = obs["cube"].position
    reach = 1.0 - torch.tanh(5.0 * norm(tcp - cube, dim=-1))
    lifted = (cube[:, 2] > obs.goal.height).float()
    penalty = 0.01 * np.sum(np.square(action), axis=-1)
    closest = torch.min(torch.abs(tcp - cube), dim=1).values
    return {
        "reward": reach + lifted - torch.as_tensor(penalty) * math.cos(0.0),
        "closest": closest,
        "tensors_in": isinstance(tcp, torch.Tensor) and isinstance(action, np.ndarray),
        "fields": sorted(obs),
    }
"""


@pytest.fixture(scope="module")
def torch_reward() -> Iterator[SandboxedFunction]:
    with SandboxedFunction(TORCH_REWARD, limits=LIMITS) as fn:
        yield fn


def test_dense_reward_with_numpy_and_torch_on_a_batch(torch_reward: SandboxedFunction) -> None:
    generator = torch.Generator().manual_seed(0)
    tcp = torch.rand(8, 3, generator=generator, dtype=torch.float64)
    cube = torch.rand(8, 3, generator=generator, dtype=torch.float64)
    action = np.linspace(-1.0, 1.0, 8 * 7).reshape(8, 7)
    obs = {"tcp": {"position": tcp}, "cube": {"position": cube}, "goal": {"height": 0.5}}

    out = torch_reward(obs=obs, action=action)

    assert isinstance(out, dict)
    t, c = tcp.numpy(), cube.numpy()
    expected = (
        1.0
        - np.tanh(5.0 * np.linalg.norm(t - c, axis=-1))
        + (c[:, 2] > 0.5)
        - 0.01 * np.sum(action**2, axis=-1)
    )
    reward = out["reward"]
    assert isinstance(reward, np.ndarray) and reward.shape == (8,)
    np.testing.assert_allclose(reward, expected, rtol=1e-6)
    np.testing.assert_allclose(out["closest"], np.abs(t - c).min(axis=1))
    assert out["tensors_in"] is True
    assert out["fields"] == ["cube", "goal", "tcp"]
    assert torch_reward.startup_s is not None
    print(f"sandbox start-up with torch: {torch_reward.startup_s:.2f} s")


def test_missing_state_field_is_named(torch_reward: SandboxedFunction) -> None:
    obs = {"tcp": {"pos": torch.zeros(1, 3)}, "cube": {"position": torch.zeros(1, 3)}, "goal": {}}
    with pytest.raises(SandboxError) as info:
        torch_reward(obs=obs, action=np.zeros((1, 7)))
    line = line_of(TORCH_REWARD, "tcp = obs.tcp.position")
    assert str(info.value) == (
        f"reward code line {line}: AttributeError: obs.tcp has no field 'position' (fields: pos)"
    )


def test_torch_allocation_over_the_memory_limit(torch_reward: SandboxedFunction) -> None:
    obs = {
        "tcp": {"position": torch.zeros(1, 3)},
        "cube": {"position": torch.ones(1, 3)},
        "goal": {"height": 0.5},
    }
    with pytest.raises(
        SandboxError, match=r"^reward code exceeded its memory limit of 256 MB"
    ) as info:
        torch_reward(obs=obs, action=np.zeros((1, 7)), allocate=True)
    assert info.value.reason == "memory"
    assert info.value.line == line_of(TORCH_REWARD, "torch.ones(2**28)")
    out = torch_reward(obs=obs, action=np.zeros((1, 7)))
    assert isinstance(out, dict)
    np.testing.assert_allclose(out["reward"], [1.0 - np.tanh(5.0 * np.sqrt(3.0)) + 1.0])


# --- the wire format and the state namespace --------------------------------------------------


def test_codec_round_trip_keeps_arrays_and_makes_namespaces() -> None:
    value = {
        "a": np.arange(6, dtype=np.int16).reshape(2, 3),
        "b": [1, 2.5, None, True],
        "c": (np.float32(2),),
    }
    back = decode(encode(value))
    assert isinstance(back, dict)
    np.testing.assert_array_equal(back["a"], value["a"])
    assert back["a"].dtype == np.int16 and back["a"].flags.writeable
    assert back["b"] == [1, 2.5, None, True] and back["c"] == (2.0,)
    ns = decode(encode({"obs": {"cube": {"p": 1.0}}}), namespaces=True)
    assert isinstance(ns, AttrNamespace)
    assert ns.obs.cube.p == 1.0  # type: ignore[attr-defined]


def test_codec_refuses_malformed_messages() -> None:
    good = encode({"a": np.zeros(4)})
    header_len = int.from_bytes(good[:8], "little")
    header = json.loads(good[8 : 8 + header_len])
    header["v"]["d"][0][1]["a"][1] = "object"
    forged = json.dumps(header).encode()
    bad_dtype = len(forged).to_bytes(8, "little") + forged + good[8 + header_len :]
    for data in (b"", b"\xff" * 16, good[:-1], bad_dtype):
        with pytest.raises(CodecError):
            decode(data)


def test_namespace_is_read_only() -> None:
    ns = AttrNamespace({"cube": 1.0}, "obs")
    with pytest.raises(AttributeError, match="read-only"):
        ns.cube = 2.0
    with pytest.raises(AttributeError, match=r"obs has no field 'ball' \(fields: cube\)"):
        _ = ns.ball
