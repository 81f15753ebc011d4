"""The trainer's handle on a Text2Reward reward: task state and action in, a checked (N,) tensor out.

The reward code is untrusted (an LLM wrote it, or a user), so it runs only in the sandbox, and
what it returns is checked before training sees it: one number per env, real-valued, finite.
Anything wrong is one :class:`~lgrl.sandbox.SandboxError` line, which the generator can hand back to
the LLM as it is.
"""

from __future__ import annotations

import ast

import numpy as np
import torch
from numpy.typing import NDArray

from lgrl.closing import Closing
from lgrl.envs.state import TaskState
from lgrl.sandbox import CheckedCode, SandboxedFunction, SandboxError, SandboxLimits, Value
from lgrl.sandbox import check_source as sandbox_check
from lgrl.text2reward.description import ENTRY, PARAMETERS
from lgrl.text2reward.fields import EnvAbstraction

LABEL = "reward code"


def check_reward_source(source: str, label: str = LABEL) -> CheckedCode:
    """The sandbox's static check plus the signature the caller relies on: ``(env, action)``.

    The sandbox passes the arguments by name, so other parameter names would fail at the first
    call; refusing them here says so in words before any process starts.
    """
    checked = sandbox_check(source, ENTRY, label)
    tree = ast.parse(source)
    entry = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == ENTRY)
    args = entry.args
    names = tuple(a.arg for a in args.posonlyargs + args.args)
    extra = args.vararg or args.kwarg or args.kwonlyargs or args.posonlyargs
    if names != PARAMETERS or extra:
        wanted = ", ".join(PARAMETERS)
        raise SandboxError(
            f"{label} line {entry.lineno}: {ENTRY} must take exactly the parameters ({wanted}), "
            f"not ({ast.unparse(args)})",
            reason="refused",
            line=entry.lineno,
        )
    return checked


def reward_array(value: Value, num_envs: int, label: str = LABEL) -> NDArray[np.float32]:
    """``value`` as an (N,) float32 array; a one-line error for a wrong type, dtype or shape."""
    if isinstance(value, bool | int | float):
        raise _bad_result(label, f"one number ({value!r}); it must return one reward per env")
    if isinstance(value, list | tuple):
        try:
            value = np.asarray(value)
        except ValueError as err:
            raise _bad_result(label, f"a ragged list ({err})") from None
    if not isinstance(value, np.ndarray):
        raise _bad_result(label, f"a {type(value).__name__}, not an array")
    if value.dtype.kind not in "biuf":
        raise _bad_result(label, f"an array of dtype {value.dtype}; rewards must be real numbers")
    if value.shape != (num_envs,):
        raise _bad_result(label, f"shape {value.shape}; expected ({num_envs},), one reward per env")
    huge = np.isfinite(value) & (np.abs(value) > np.finfo(np.float32).max)
    if huge.any():  # the cast would turn them into inf, and the message would blame the code's inf
        raise _bad_result(
            label,
            f"values beyond float32's range (e.g. {float(value[huge][0]):.3g}); keep rewards small",
        )
    return value.astype(np.float32)


def require_finite(reward: NDArray[np.float32], label: str = LABEL) -> None:
    """Refuse NaN and inf rewards, naming which and for how many envs."""
    bad = ~np.isfinite(reward)
    if bad.any():
        kinds = [
            k for k, hit in (("NaN", np.isnan(reward)), ("inf", np.isinf(reward))) if hit.any()
        ]
        first = int(np.flatnonzero(bad)[0])
        raise SandboxError(
            f"{label} returned {' and '.join(kinds)} for {int(bad.sum())} of {reward.size} env(s) "
            f"(first: env {first}); guard divisions and logarithms",
            reason="exception",
        )


def _bad_result(label: str, what: str) -> SandboxError:
    return SandboxError(f"{label} returned {what}", reason="exception")


class RewardFunction(Closing):
    """``reward(state, action)`` -> (N,) float32 tensor on the state's device.

    Owns one :class:`SandboxedFunction` (its child starts on the first call, or on :meth:`start`);
    close it, or use it as a context manager.
    """

    def __init__(
        self,
        source: str,
        abstraction: EnvAbstraction,
        limits: SandboxLimits | None = None,
        label: str = LABEL,
    ):
        self.abstraction = abstraction
        self.label = label
        self.checked = check_reward_source(source, label)
        self.sandbox = SandboxedFunction(source, entry=ENTRY, limits=limits, label=label)

    def start(self) -> None:
        """Start the sandbox child now (start-up errors surface here, not at the first step)."""
        self.sandbox.start()

    def evaluate(
        self, state: TaskState, action: torch.Tensor, finite: bool = True
    ) -> NDArray[np.float32]:
        """The checked (N,) rewards as an array; ``finite=False`` lets NaN/inf through (to count
        them, as ``lgrl reward check`` does)."""
        n = state.num_envs
        if action.shape[0] != n:
            raise SandboxError(
                f"{self.label}: got {action.shape[0]} action(s) for {n} env(s)", reason="input"
            )
        env = self.abstraction.state(state)
        act = action.detach().to("cpu", torch.float32).numpy()
        reward = reward_array(self.sandbox(env=env, action=act), n, self.label)
        if finite:
            require_finite(reward, self.label)
        return reward

    def __call__(self, state: TaskState, action: torch.Tensor) -> torch.Tensor:
        reward = self.evaluate(state, action)
        return torch.from_numpy(reward).to(state.tcp_pose.device)

    def close(self) -> None:
        self.sandbox.close()
