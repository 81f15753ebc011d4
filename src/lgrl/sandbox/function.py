"""The parent-side handle on sandboxed code: one long-lived child, replaced after it fails.

The owner (a training process) calls the code like a function; whatever the code does, the owner
gets a value or a one-line :class:`SandboxError` and keeps running. A child that raised or hit the
CPU or memory limit inside the interpreter keeps serving; one that died, hung past the wall-clock
limit or sent a malformed reply is discarded, and the next call starts a fresh one.
"""

from __future__ import annotations

import multiprocessing
import signal
import threading
import time
import weakref
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import Final, cast, get_args

from lgrl.closing import Closing
from lgrl.sandbox.codec import CodecError, Value, decode, encode
from lgrl.sandbox.errors import Reason, SandboxError
from lgrl.sandbox.limits import SandboxLimits
from lgrl.sandbox.static_check import CheckedCode, check_source
from lgrl.sandbox.worker import serve

#: Same start method as the project's CPU env workers: a fork of a small, clean server process,
#: cheaper than ``spawn`` and free of the training process's threads and CUDA state.
START_METHOD: Final = "forkserver"
_REASONS: frozenset[str] = frozenset(get_args(Reason))


class _Child:
    """One child process and the parent's end of its pipe."""

    def __init__(self, process: BaseProcess, conn: Connection):
        self.process = process
        self.conn = conn
        self.finalizer: weakref.finalize[[bool], SandboxedFunction] | None = None

    def stop(self, kill: bool = False) -> int | None:
        """End the child (politely: close its pipe; else SIGKILL) and return its exit code."""
        self.conn.close()
        if not kill:
            self.process.join(timeout=2.0)
        if self.process.is_alive():
            self.process.kill()
        self.process.join(timeout=5.0)
        return self.process.exitcode


class SandboxedFunction(Closing):
    """``fn(**kwargs)`` runs the checked code's ``entry`` in a limited child process.

    The source is checked when the handle is made (no process starts for refused code); the child
    starts on the first call or on :meth:`start`. Arguments are numbers, numpy arrays, torch
    tensors (CPU copies are sent; they arrive as tensors when the code imports torch, else as
    arrays), dataclasses and nested dicts or lists of them; dicts arrive as read-only namespaces
    (``obs.cube.position`` or ``obs["cube"]``). The result comes back as numbers, numpy arrays
    (tensors are converted), or lists/tuples/dicts of them.
    """

    def __init__(
        self,
        source: str,
        entry: str = "compute_dense_reward",
        limits: SandboxLimits | None = None,
        label: str = "reward code",
    ):
        self.checked: CheckedCode = check_source(source, entry, label)
        self.limits = limits or SandboxLimits()
        self.label = label
        #: Children started so far (more than one after failures that ended a child).
        self.starts = 0
        #: Wall-clock seconds the latest child took from start to ready (torch's import included).
        self.startup_s: float | None = None
        self._child: _Child | None = None
        self._closed = False
        self._lock = threading.Lock()

    def start(self) -> None:
        """Start the child now rather than on the first call (and raise its start-up errors)."""
        with self._lock:
            self._running_child()

    def __call__(self, **kwargs: object) -> Value:
        with self._lock:
            try:
                payload = encode(kwargs, keep_tensors=self.checked.uses_torch)
            except CodecError as err:
                raise SandboxError(f"{self.label}: {err}", reason="input") from None
            child = self._running_child()
            reply = self._exchange(child, payload, self.limits.call_timeout_s)
            if reply.get("ok") is True:
                return cast(Value, reply.get("value"))
            raise self._error(reply)

    def close(self) -> None:
        """Stop the child; later calls raise :class:`SandboxError` (reason ``closed``)."""
        with self._lock:
            self._closed = True
            self._discard(kill=False)

    # the child's life

    def _running_child(self) -> _Child:
        if self._closed:
            raise SandboxError(f"{self.label}: the sandbox is closed", reason="closed")
        if self._child is not None:
            return self._child
        ctx = multiprocessing.get_context(START_METHOD)
        parent_conn, child_conn = ctx.Pipe(duplex=True)
        args = (child_conn, self.checked.source, self.checked.entry, self.label, self.limits)
        process = ctx.Process(target=serve, args=args, name="lgrl-sandbox", daemon=True)
        began = time.perf_counter()
        process.start()
        child_conn.close()
        self._child = child = _Child(process, parent_conn)
        self.starts += 1
        child.finalizer = weakref.finalize(self, child.stop, True)  # a dropped handle ends it too
        reply = self._exchange(child, None, self.limits.start_timeout_s, starting=True)
        if reply.get("ok") is not True:
            self._discard(kill=False)  # the child ends itself after reporting
            raise self._error(reply)
        self.startup_s = time.perf_counter() - began
        return child

    def _discard(self, kill: bool) -> int | None:
        child, self._child = self._child, None
        if child is None:
            return None
        if child.finalizer is not None:
            child.finalizer.detach()
        return child.stop(kill)

    def _exchange(
        self, child: _Child, payload: bytes | None, timeout: float, starting: bool = False
    ) -> dict[str, object]:
        """Send ``payload`` (if any) and wait for the reply; any failure discards the child."""
        limit = f"{timeout} s to start" if starting else f"{timeout} s per call"
        max_bytes = int(self.limits.memory_mb * 2**21) + 2**24  # the child cannot build more
        try:
            if payload is not None:
                child.conn.send_bytes(payload)
            if not child.conn.poll(timeout):
                self._discard(kill=True)
                raise SandboxError(
                    f"{self.label} exceeded its wall-clock limit of {limit}; its process was "
                    "replaced",
                    reason="wall_clock",
                )
            data = child.conn.recv_bytes(max_bytes)
        except (EOFError, OSError):
            raise self._death(self._discard(kill=False)) from None
        except BaseException:  # e.g. Ctrl-C while waiting: a late reply would answer the next call
            self._discard(kill=True)
            raise
        problem = "not a reply"
        try:
            reply = decode(data)
        except CodecError as err:
            reply, problem = None, str(err)
        if not isinstance(reply, dict) or not isinstance(reply.get("ok"), bool):
            self._discard(kill=True)
            raise SandboxError(
                f"{self.label} sent a malformed reply ({problem}); its process was replaced",
                reason="crash",
            )
        return reply

    # messages

    def _error(self, reply: dict[str, object]) -> SandboxError:
        """The one-line error for a failure the child reported."""
        raw_reason = reply.get("reason")
        reason = cast(Reason, raw_reason if raw_reason in _REASONS else "exception")
        raw_line = reply.get("line")
        line = raw_line if isinstance(raw_line, int) and not isinstance(raw_line, bool) else None
        detail = str(reply.get("detail", ""))
        message = reply.get("message")
        if isinstance(message, str):
            text = message
        elif reason == "cpu":
            at = f" (stopped at line {line})" if line else ""
            text = f"{self.label} exceeded its CPU-time limit of {self._cpu} s{at}"
        elif reason == "memory":
            at = f" (line {line}: {detail})" if line else f" ({detail})"
            text = f"{self.label} exceeded its memory limit of {self.limits.memory_mb:g} MB{at}"
        else:
            text = f"{self.label} line {line}: {detail}" if line else f"{self.label}: {detail}"
        return SandboxError(text, reason=reason, line=line)

    def _death(self, exitcode: int | None) -> SandboxError:
        """The one-line error for a child that ended without replying."""
        after = "; the next call starts a new process"
        if exitcode is not None and exitcode < 0:
            signum = -exitcode
            if signum == signal.SIGXCPU:
                return SandboxError(
                    f"{self.label} exceeded its CPU-time limit of {self._cpu} s (stopped inside one "
                    f"long native call){after}",
                    reason="cpu",
                )
            name = signal.Signals(signum).name if signum in signal.valid_signals() else signum
            if signum == signal.SIGKILL:
                return SandboxError(
                    f"{self.label}'s process was killed (SIGKILL), likely by the system's "
                    f"out-of-memory killer{after}",
                    reason="crash",
                )
            return SandboxError(f"{self.label}'s process crashed ({name}){after}", reason="crash")
        return SandboxError(
            f"{self.label}'s process ended unexpectedly (exit status {exitcode}){after}",
            reason="crash",
        )

    @property
    def _cpu(self) -> float:
        return float(self.limits.cpu_seconds)
