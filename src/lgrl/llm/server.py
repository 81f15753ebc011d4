"""A llama.cpp OpenAI-compatible server on the loopback interface, for the length of a ``with``.

The tests and the real-LLM benchmark run lgrl's OpenAI client against a real server (its error
bodies, JSON modes, token limits and speed), not only against fakes: ``llama-cpp-python``'s own
server (``python -m llama_cpp.server``) with a GGUF model, on a free port of 127.0.0.1.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from types import TracebackType

from lgrl.llm.errors import LLMConfigError
from lgrl.llm.local import model_file

#: Seconds a server may take to load its model and answer its first request for the model list.
START_TIMEOUT_S = 120.0


def free_port() -> int:
    """A loopback port nobody listens on now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class LlamaServer:
    """``python -m llama_cpp.server`` serving ``model`` (a GGUF file; the embedded model when
    None) at :attr:`base_url` until the ``with`` ends. A model file that is missing, or a server
    that exits or does not answer within ``start_timeout_s``, is a one-line
    :class:`~lgrl.llm.errors.LLMConfigError` naming it (and the last line the server printed)."""

    def __init__(
        self,
        model: str | None = None,
        n_ctx: int = 8192,
        n_threads: int = 1,
        start_timeout_s: float = START_TIMEOUT_S,
    ):
        self.model_path = model_file(model)
        self.n_ctx = n_ctx
        self.n_threads = n_threads
        self.start_timeout_s = start_timeout_s
        self.port = free_port()
        self.base_url = f"http://127.0.0.1:{self.port}/v1"
        self._proc: subprocess.Popen[bytes] | None = None
        self._log = tempfile.TemporaryFile()  # noqa: SIM115  (closed by stop(), at the with's end)

    def __enter__(self) -> LlamaServer:
        command = [
            sys.executable, "-m", "llama_cpp.server", "--model", str(self.model_path),
            "--host", "127.0.0.1", "--port", str(self.port), "--n_ctx", str(self.n_ctx),
            "--n_threads", str(self.n_threads), "--n_threads_batch", str(self.n_threads),
        ]  # fmt: skip
        self._proc = subprocess.Popen(command, stdout=self._log, stderr=subprocess.STDOUT)
        try:
            self._wait_until_up()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self.stop()

    def stop(self) -> None:
        if self._proc is not None and self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._log.close()

    def _wait_until_up(self) -> None:
        assert self._proc is not None
        deadline = time.monotonic() + self.start_timeout_s
        while time.monotonic() < deadline:
            if self._proc.poll() is not None:
                raise LLMConfigError(
                    f"the llama.cpp server for {self.model_path.name} exited with code "
                    f"{self._proc.returncode} at start ({self._last_line()})"
                )
            try:
                with urllib.request.urlopen(f"{self.base_url}/models", timeout=2):
                    return
            except (urllib.error.URLError, OSError):
                time.sleep(0.25)
        raise LLMConfigError(
            f"the llama.cpp server for {self.model_path.name} did not answer at {self.base_url} "
            f"within {self.start_timeout_s:g} s ({self._last_line()})"
        )

    def _last_line(self) -> str:
        self._log.seek(0)
        lines = [line.strip() for line in self._log.read().decode(errors="replace").splitlines()]
        lines = [line for line in lines if line]
        return lines[-1][:200] if lines else "it printed nothing"
