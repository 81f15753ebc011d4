"""A scripted OpenAI-compatible chat-completions server on 127.0.0.1 for tests.

Tests drive the real ``openai`` client against it. Each request is answered by a responder: a
function of the request, or a list of replies served in order (the last one repeats). A reply is
assistant text (wrapped into a chat completion) or a :class:`Reply` for errors, delays and garbage.
:class:`ScriptedPlanners` is a responder that plays the four LGRL planners from a known plan.
"""

from __future__ import annotations

import contextlib
import json
import re
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from lgrl.planning.plan import Plan

#: Phrase opening each planner's system prompt, to tell the planners apart.
PLANNER_MARKERS = {
    "task": "You are the task planner",
    "modality": "You are the affordance modality identifier",
    "pick": "You are the pick affordance planner",
    "transport": "You are the transport affordance planner",
}


@dataclass(frozen=True)
class Reply:
    """One scripted answer. ``content`` becomes a chat completion unless ``body``/``raw`` is given."""

    content: str | None = None
    status: int = 200
    body: bytes | None = None  # an HTTP body sent as it is
    content_type: str = "application/json"
    raw: bytes | None = None  # bytes sent without any HTTP framing
    delay_s: float = 0.0
    headers: dict[str, str] = field(default_factory=dict)

    @classmethod
    def error(cls, status: int, message: str = "scripted error", **kw: Any) -> Reply:
        payload = {"error": {"message": message, "type": "server_error", "code": status}}
        return cls(status=status, body=json.dumps(payload).encode(), **kw)


@dataclass(frozen=True)
class Request:
    body: dict[str, Any]
    headers: dict[str, str]

    @property
    def messages(self) -> list[dict[str, str]]:
        return self.body.get("messages", [])

    def planner(self) -> str:
        """Which planner sent this request (by its system prompt), or '' if none."""
        system = next((m["content"] for m in self.messages if m["role"] == "system"), "")
        return next((name for name, mark in PLANNER_MARKERS.items() if system.startswith(mark)), "")

    def first_user_message(self) -> str:
        return next(m["content"] for m in self.messages if m["role"] == "user")


Responder = Callable[[Request], "Reply | str"] | Sequence["Reply | str"]


def completion(content: str, model: str = "fake-model") -> dict[str, Any]:
    return {
        "id": "chatcmpl-test",
        "object": "chat.completion",
        "created": int(time.time()),
        "model": model,
        "choices": [
            {
                "index": 0,
                "message": {"role": "assistant", "content": content},
                "finish_reason": "stop",
            }
        ],
        "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2},
    }


class FakeLLMServer:
    """``with FakeLLMServer(responder) as server:`` then point a client at ``server.base_url``."""

    def __init__(self, responder: Responder):
        self.responder = responder
        self.requests: list[Request] = []
        self._lock = threading.Lock()
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), self._handler_class())
        self._httpd.daemon_threads = True
        self.base_url = f"http://127.0.0.1:{self._httpd.server_address[1]}/v1"
        self._thread = threading.Thread(target=self._httpd.serve_forever, daemon=True)

    @property
    def count(self) -> int:
        return len(self.requests)

    def __enter__(self) -> FakeLLMServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()

    def _reply_for(self, request: Request) -> Reply:
        with self._lock:
            self.requests.append(request)
            index = len(self.requests) - 1
        if callable(self.responder):
            reply = self.responder(request)
        else:
            reply = self.responder[min(index, len(self.responder) - 1)]
        return Reply(content=reply) if isinstance(reply, str) else reply

    def _handler_class(self) -> type[BaseHTTPRequestHandler]:
        server = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:  # noqa: N802 (http.server's naming)
                length = int(self.headers.get("content-length", 0))
                try:
                    body = json.loads(self.rfile.read(length) or b"{}")
                except ValueError:
                    body = {}
                reply = server._reply_for(Request(body, dict(self.headers)))
                time.sleep(reply.delay_s)
                with contextlib.suppress(BrokenPipeError, ConnectionResetError):
                    self._send(reply, body.get("model", "fake-model"))  # unless the client gave up

            def _send(self, reply: Reply, model: str) -> None:
                if reply.raw is not None:
                    self.wfile.write(reply.raw)
                    self.close_connection = True
                    return
                if reply.body is not None:
                    payload = reply.body
                else:
                    payload = json.dumps(completion(reply.content or "", model)).encode()
                self.send_response(reply.status)
                self.send_header("Content-Type", reply.content_type)
                self.send_header("Content-Length", str(len(payload)))
                for key, value in reply.headers.items():
                    self.send_header(key, value)
                self.end_headers()
                self.wfile.write(payload)

            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
                pass

        return Handler


class ScriptedPlanners:
    """Answers each planner's prompt from a known plan, like a perfect LLM would.

    ``wrap`` dresses the JSON (fences, prose); ``overrides`` maps a planner name to a list of
    replies used (in order) before the correct one.
    """

    def __init__(self, plan: Plan, wrap=lambda s: s, overrides: dict[str, list[str]] | None = None):
        self.plan = plan
        self.wrap = wrap
        self.overrides = {k: list(v) for k, v in (overrides or {}).items()}

    def __call__(self, request: Request) -> str:
        planner = request.planner()
        if self.overrides.get(planner):
            return self.overrides[planner].pop(0)
        return self.wrap(json.dumps(self.answer(planner, request.first_user_message())))

    def answer(self, planner: str, prompt: str) -> dict:
        steps = self.plan.primitives
        if planner == "task":
            calls = [s.model_dump(mode="json", exclude={"alternatives"}) for s in steps]
            return {"reasoning": "as scripted", "primitives": calls}
        if planner == "modality":
            step = steps[int(re.search(r"step (\d+) of", prompt).group(1)) - 1]
            return {"alternatives": [a.description for a in step.alternatives]}
        wanted = re.search(r'Alternative: "(.*)"', prompt).group(1)
        alternative = next(a for s in steps for a in s.alternatives if a.description == wanted)
        return alternative.spec.model_dump(mode="json")
