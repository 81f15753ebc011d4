"""The sandbox child: checks the code again, limits itself, runs the code, serves calls.

It runs in its own process (started by :class:`lgrl.sandbox.function.SandboxedFunction`) so that a
limit can stop it, or a crash end it, without touching the training process. Start-up order
matters: imports (numpy; torch only if the code imports it) come before ``RLIMIT_AS`` is set, so
the memory limit measures the code, not the libraries. Every message to the parent goes through
:mod:`lgrl.sandbox.codec` (never pickle) and is a dict: ``{"ok": True, "value": ...}`` or
``{"ok": False, "reason": ..., "detail": ..., "line": ...}``.
"""

from __future__ import annotations

import os
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from lgrl.sandbox.codec import CodecError, decode, encode
from lgrl.sandbox.errors import SandboxError
from lgrl.sandbox.limits import (
    CpuBudget,
    CpuTimeExceeded,
    SandboxLimits,
    cap_memory,
    forbid_files_and_cores,
)
from lgrl.sandbox.namespace import AttrNamespace
from lgrl.sandbox.runtime import RuntimeRefusal, build_modules, compile_guarded, make_globals
from lgrl.sandbox.static_check import check_source, code_filename
from lgrl.stop_signals import leave_stop_signals_to_the_parent


def serve(conn: Connection, source: str, entry: str, label: str, limits: SandboxLimits) -> None:
    """Child main: set up, report ``ready`` (or why not), then answer calls until the pipe closes."""
    started = time.perf_counter()
    leave_stop_signals_to_the_parent()
    warnings.simplefilter("ignore")  # numeric warnings would go, once per call site, to its stderr
    _quiet_stderr()
    try:
        served = _set_up(source, entry, label, limits)
    except BaseException as exc:  # report anything, then end: the parent raises it
        conn.send_bytes(encode(_failure(exc, label)))
        return
    conn.send_bytes(encode({"ok": True, "startup_s": time.perf_counter() - started}))
    while True:
        try:
            request = conn.recv_bytes()
        except (EOFError, OSError):  # the parent closed the pipe or died
            return
        conn.send_bytes(served.answer(request))


def _quiet_stderr() -> None:
    """Point the child's stderr at /dev/null: all it has to say goes to the parent through the
    pipe, while what C code prints would reach the user's terminal around the one-line error
    (numpy, out of memory, tries to import its own exception module, which the sandbox refuses,
    and prints that refusal's traceback). Done before the limits forbid opening files."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    os.close(devnull)


@dataclass
class _Served:
    """The code's entry function, ready to be called under the CPU budget."""

    fn: Callable[..., object]
    label: str
    budget: CpuBudget
    tensor_factory: Callable[[Any], object] | None

    def answer(self, request: bytes) -> bytes:
        try:
            kwargs = decode(request, namespaces=True, tensor_factory=self.tensor_factory)
            if not isinstance(kwargs, AttrNamespace):
                raise CodecError("the call's arguments are not a dict")
            with self.budget.armed():
                result = self.fn(**kwargs.as_dict())
                return encode({"ok": True, "value": result})
        except BaseException as exc:
            return encode(_failure(exc, self.label))


def _set_up(source: str, entry: str, label: str, limits: SandboxLimits) -> _Served:
    checked = check_source(source, entry, label)  # again: defense in depth, it costs microseconds
    modules = build_modules(checked.modules)
    tensor_factory: Callable[[Any], object] | None = None
    if checked.uses_torch:
        import torch

        torch.set_num_threads(1)  # a reward is small work; threads would only add arenas and noise
        tensor_factory = torch.from_numpy
    _warm_numpy()
    code = compile_guarded(checked)
    env = make_globals(modules)
    forbid_files_and_cores()
    cap_memory(limits.memory_mb)
    budget = CpuBudget(limits.cpu_seconds)
    with budget.armed():
        exec(code, env)  # the code's top level: defines the entry function
    fn = env[entry]
    if not callable(fn):
        raise SandboxError(f"{label}: {entry!r} is not a function", reason="refused")
    return _Served(fn, label, budget, tensor_factory)


def _warm_numpy() -> None:
    """Run numpy's reductions once before the code's import hook exists. ``ndarray.sum`` and
    friends import ``numpy.core._methods`` lazily, through the calling frame's ``__import__``: the
    first call from sandboxed code would otherwise be refused as an import."""
    import numpy as np

    a = np.ones((2, 2))
    b = a > 0
    for x in (a, b):
        x.sum(), x.mean(), x.std(), x.var(), x.max(), x.min(), x.prod(), x.any(), x.all()
        x.cumsum(), x.argmax(), x.argmin(), x.clip(0, 1), x.round()


def _failure(exc: BaseException, label: str) -> dict[str, object]:
    """Why a run failed, for the parent to turn into a one-line SandboxError."""
    line = _code_line(exc, label)
    if isinstance(exc, CpuTimeExceeded):
        return {"ok": False, "reason": "cpu", "detail": "", "line": line}
    if isinstance(exc, MemoryError) or (
        isinstance(exc, RuntimeError) and "can't allocate memory" in str(exc)  # torch's allocator
    ):
        return {"ok": False, "reason": "memory", "detail": type(exc).__name__, "line": line}
    if isinstance(exc, SandboxError):  # already a whole message
        return {"ok": False, "reason": exc.reason, "message": str(exc), "line": exc.line}
    if isinstance(exc, RuntimeRefusal):
        return {"ok": False, "reason": "refused", "detail": str(exc), "line": line}
    if isinstance(exc, CodecError):
        detail = f"cannot return the result: {exc}"
        return {"ok": False, "reason": "exception", "detail": detail, "line": line}
    detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return {"ok": False, "reason": "exception", "detail": detail, "line": line}


def _code_line(exc: BaseException, label: str) -> int | None:
    """The innermost line of the untrusted code in ``exc``'s traceback."""
    filename = code_filename(label)
    lines = [f.lineno for f in traceback.extract_tb(exc.__traceback__) if f.filename == filename]
    return lines[-1] if lines else None
