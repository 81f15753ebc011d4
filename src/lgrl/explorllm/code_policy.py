"""LLM code policies (CaP-style) for ExploRLLM's exploration, run in lgrl's sandbox.

Two functions, as in the paper: high-level code ``choose_action(state) -> (primitive, index)``
picks the primitive and its object from the detected scene; low-level code
``affordance(crop, primitive) -> (C, C) heat-map`` scores the chosen object's crop, and the residual
is sampled from the normalised map. Both are untrusted text: they run only in
:class:`lgrl.sandbox.SandboxedFunction` children, and every answer is validated (index in range,
finite non-negative map of the crop's shape); a call that fails counts as a code error and the
caller falls back to its own policy for that step.

Offline, the shipped files in ``lgrl/explorllm/code/`` are used; their headers record that they
are authored reference code, not model output. :func:`best_candidate` scores several candidates on
rollouts and keeps the best, the paper's selection of generated code.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from lgrl.closing import Closing
from lgrl.errors import LgrlError
from lgrl.explorllm.observe import Perceived
from lgrl.explorllm.perception import pixel_to_residual
from lgrl.fileio import TextTooLongError, read_text_at_most
from lgrl.sandbox import SandboxedFunction, SandboxError, SandboxLimits
from lgrl.sandbox.static_check import MAX_SOURCE_CHARS

HIGH_LEVEL_ENTRY = "choose_action"
LOW_LEVEL_ENTRY = "affordance"
#: Shipped code: one high-level file and the low-level candidates, best first.
SHIPPED_HIGH_LEVEL = "high_level.py"
SHIPPED_LOW_LEVEL = ("low_level_solid.py", "low_level_centre.py")


class CodePolicyError(LgrlError):
    """Code-policy source that cannot be used (missing file, refused by the sandbox)."""


def shipped_source(name: str) -> str:
    return files("lgrl.explorllm").joinpath("code", name).read_text(encoding="utf-8")


def read_source(path_or_name: str) -> str:
    """A code file: a path on disk, else a shipped file's name."""
    path = Path(path_or_name)
    if path.is_file():
        try:
            return read_text_at_most(path, MAX_SOURCE_CHARS)
        except TextTooLongError:
            raise CodePolicyError(
                f"code policy file {path_or_name!r} is longer than {MAX_SOURCE_CHARS} characters, "
                "the limit for generated code"
            ) from None
    if path.is_dir():
        raise CodePolicyError(f"code policy file {path_or_name!r} is a folder; give a .py file")
    try:
        return shipped_source(path_or_name)
    except FileNotFoundError:
        raise CodePolicyError(
            f"code policy file {path_or_name!r} not found (give a path, or one of the shipped "
            f"{[SHIPPED_HIGH_LEVEL, *SHIPPED_LOW_LEVEL]})"
        ) from None


def provenance(source: str) -> str:
    """The ``# provenance:`` header line of a code file ('unknown' without one)."""
    for line in source.splitlines():
        if line.startswith("# provenance:"):
            return line.removeprefix("# provenance:").strip()
    return "unknown"


@dataclass
class CodeStep:
    """The code policy's action for a batch, and where its code failed."""

    discrete: Tensor  # (B,) primitive * M + slot
    residual: Tensor  # (B, 2) in [-1, 1]
    errors: Tensor  # (B,) bool: the code raised, timed out or answered out of range


class CodePolicy(Closing):
    """High- and low-level code, each in its own sandbox child; see the module docstring."""

    def __init__(
        self,
        high_level: str,
        low_level: str,
        num_letters: int,
        bowl_radius: float,
        seed: int = 0,
        limits: SandboxLimits | None = None,
        label: str = "code policy",
    ):
        try:
            self.high = SandboxedFunction(high_level, HIGH_LEVEL_ENTRY, limits, f"{label} (high)")
            self.low = SandboxedFunction(low_level, LOW_LEVEL_ENTRY, limits, f"{label} (low)")
        except SandboxError as err:
            raise CodePolicyError(str(err)) from None
        self.num_letters = num_letters
        self.bowl_radius = bowl_radius
        self.generator = torch.Generator().manual_seed(seed)
        self.provenance = (provenance(high_level), provenance(low_level))
        #: Messages of the latest failures, newest last (for logs).
        self.failures: list[str] = []

    @classmethod
    def shipped(cls, num_letters: int, bowl_radius: float, seed: int = 0) -> CodePolicy:
        return cls(
            shipped_source(SHIPPED_HIGH_LEVEL),
            shipped_source(SHIPPED_LOW_LEVEL[0]),
            num_letters,
            bowl_radius,
            seed,
        )

    def _state(self, perceived: Perceived, env: int) -> dict[str, object]:
        letters = perceived.detected[env, : self.num_letters].numpy().astype(np.float64)
        bowls = perceived.detected[env, self.num_letters :].numpy().astype(np.float64)
        targets = perceived.command[env, : self.num_letters] - self.num_letters
        return {
            "holding": bool(perceived.holding[env]),
            "held": int(perceived.held[env]),
            "letters": letters,
            "bowls": bowls,
            "targets": targets.clamp(min=-1).numpy().astype(np.int64),
            "bowl_radius": self.bowl_radius,
        }

    def _fail(self, message: str) -> None:
        self.failures = [*self.failures[-19:], message]

    def _one(self, perceived: Perceived, env: int) -> tuple[int, Tensor] | None:
        m = perceived.detected.shape[1]
        num_bowls = m - self.num_letters
        try:
            answer = self.high(state=self._state(perceived, env))
            if not (isinstance(answer, list | tuple) and len(answer) == 2):
                raise ValueError(f"choose_action returned {answer!r}, not (primitive, index)")
            primitive, index = (_whole_number(v, answer) for v in answer)
            count = self.num_letters if primitive == 0 else num_bowls
            if primitive not in (0, 1) or not 0 <= index < count:
                raise ValueError(f"choose_action returned ({primitive}, {index}): out of range")
            slot = index if primitive == 0 else self.num_letters + index
            crop = perceived.crops[env, slot].numpy().astype(np.float64)
            heat = _heat_map(self.low(crop=crop, primitive=primitive), crop.shape[-1])
        except (SandboxError, ValueError, TypeError, OverflowError) as err:
            self._fail(str(err))
            return None
        size = heat.shape[-1]
        flat = torch.as_tensor(heat.reshape(-1) / heat.sum())
        pixel = int(torch.multinomial(flat, 1, generator=self.generator))
        col_row = torch.tensor([pixel % size, pixel // size], dtype=torch.float32)
        return primitive * m + slot, pixel_to_residual(col_row, size)

    def act(self, perceived: Perceived) -> CodeStep:
        b = perceived.detected.shape[0]
        discrete = torch.zeros(b, dtype=torch.long)
        residual = torch.zeros(b, 2)
        errors = torch.zeros(b, dtype=torch.bool)
        for env in range(b):  # one sandbox call per env: the code is per scene, not batched
            out = self._one(perceived, env)
            if out is None:
                errors[env] = True
            else:
                discrete[env], residual[env] = out
        return CodeStep(discrete, residual, errors)

    def close(self) -> None:
        self.high.close()
        self.low.close()


def best_candidate(
    candidates: Sequence[str], score: Callable[[str], float]
) -> tuple[int, list[float]]:
    """Index of the candidate with the highest ``score`` (e.g. success over a few rollouts), and
    every score; a candidate whose score raises :class:`CodePolicyError` scores -inf."""
    scores = []
    for source in candidates:
        try:
            scores.append(score(source))
        except CodePolicyError:
            scores.append(float("-inf"))
    return int(np.argmax(scores)), scores


def _whole_number(value: object, answer: object) -> int:
    """A primitive or index from ``choose_action``: an integer, or a float that is one (numpy's
    too); not a bool, text or fraction, which ``int()`` would silently turn into one."""
    if isinstance(value, int | float | np.number) and not isinstance(value, bool | np.bool_):
        whole = not isinstance(value, float | np.floating) or (
            np.isfinite(value) and float(value).is_integer()
        )
        if whole:
            return int(value)
    raise ValueError(f"choose_action returned {answer!r}: give two whole numbers")


def _heat_map(value: object, size: int) -> NDArray[np.float64]:
    """``affordance``'s answer as a (size, size) map of weights scaled to a maximum of 1 (so that
    huge finite values cannot overflow their sum), or ValueError naming what is wrong."""
    try:
        heat = np.asarray(value, dtype=np.float64)
    except (ValueError, TypeError) as err:
        raise ValueError(
            f"affordance returned {type(value).__name__}, not numbers: {err}"
        ) from None
    if heat.shape != (size, size):
        raise ValueError(f"affordance returned shape {heat.shape}, not ({size}, {size})")
    if not np.isfinite(heat).all():
        raise ValueError("affordance returned NaN or infinite values")
    if (heat < 0).any():
        raise ValueError("affordance returned negative values")
    peak = heat.max()
    if peak <= 0:
        raise ValueError("affordance returned an all-zero heat-map")
    scaled: NDArray[np.float64] = heat / peak
    return scaled
